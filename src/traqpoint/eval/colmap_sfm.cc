// COLMAP database (sqlite3), headless colmap runs with kept logs, model_analyzer parsing.
#include "traqpoint/eval/colmap_sfm.h"

#include <sqlite3.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

constexpr int64_t kMaxNumImages = 2147483647;
constexpr int kSimpleRadial = 2, kPinhole = 1;  // COLMAP camera model ids

// The tables of COLMAP 3.8 (checked against `colmap database_creator`).
const char* kSchema = R"SQL(
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL,
  prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL,
  F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)SQL";

class Db {
 public:
  explicit Db(const fs::path& path) : path_(path) {
    if (sqlite3_open(path.c_str(), &db_) != SQLITE_OK)
      THROW_USER_ERROR("cannot create COLMAP database ", path.string(), ": ", sqlite3_errmsg(db_));
  }
  // Finalizes every statement it prepared: an error thrown between Prepare and the end of a
  // function would otherwise leave them open, and sqlite3_close then refuses to close the
  // connection (SQLITE_BUSY), leaking it and keeping the file open.
  ~Db() {
    for (auto* st : statements_) sqlite3_finalize(st);
    sqlite3_close(db_);
  }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  void Exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string msg = err ? err : "?";
      sqlite3_free(err);
      THROW_USER_ERROR("sqlite error in ", path_.string(), ": ", msg);
    }
  }
  sqlite3_stmt* Prepare(const char* sql) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db_, sql, -1, &st, nullptr) != SQLITE_OK)
      THROW_USER_ERROR("sqlite error in ", path_.string(), ": ", sqlite3_errmsg(db_));
    statements_.push_back(st);  // finalized by the destructor
    return st;
  }
  void Step(sqlite3_stmt* st) {
    if (sqlite3_step(st) != SQLITE_DONE)
      THROW_USER_ERROR("sqlite error in ", path_.string(), ": ", sqlite3_errmsg(db_));
    sqlite3_reset(st);
    sqlite3_clear_bindings(st);
  }

 private:
  fs::path path_;
  sqlite3* db_ = nullptr;
  std::vector<sqlite3_stmt*> statements_;
};

std::string Quote(const std::string& s) { return "'" + s + "'"; }

// Runs a shell command with its output in `log`; returns the exit status.
int RunLogged(const std::string& cmd, const fs::path& log) {
  fs::create_directories(log.parent_path());
  const std::string full =
      "QT_QPA_PLATFORM=offscreen " + cmd + " > " + Quote(log.string()) + " 2>&1";
  { std::ofstream(log.string() + ".cmd") << full << "\n"; }
  const int rc = std::system(full.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

std::string LastLines(const fs::path& log, int n) {
  std::ifstream in(log);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  std::string out;
  for (size_t i = lines.size() > size_t(n) ? lines.size() - n : 0; i < lines.size(); ++i)
    out += "\n  " + lines[i];
  return out;
}

}  // namespace

int64_t ColmapPairId(int64_t image_id1, int64_t image_id2) {
  if (image_id1 > image_id2) std::swap(image_id1, image_id2);
  return kMaxNumImages * image_id1 + image_id2;
}

namespace {

void WriteColmapDatabaseTo(const fs::path& path, const std::vector<SfmImage>& images,
                           const std::vector<SfmPairMatches>& pairs,
                           const ColmapCameraOptions& camera) {
  Db db(path);
  db.Exec("PRAGMA journal_mode=OFF;");  // a fresh file renamed into place: no journal needed
  db.Exec(kSchema);
  db.Exec("BEGIN TRANSACTION;");
  sqlite3_stmt* cam = db.Prepare(
      "INSERT INTO cameras (camera_id, model, width, height, params, prior_focal_length) "
      "VALUES (?, ?, ?, ?, ?, ?);");
  sqlite3_stmt* img =
      db.Prepare("INSERT INTO images (image_id, name, camera_id) VALUES (?, ?, ?);");
  sqlite3_stmt* kp =
      db.Prepare("INSERT INTO keypoints (image_id, rows, cols, data) VALUES (?, ?, ?, ?);");
  sqlite3_stmt* desc =
      db.Prepare("INSERT INTO descriptors (image_id, rows, cols, data) VALUES (?, ?, ?, ?);");
  const bool shared = camera.fx > 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const SfmImage& im = images[i];
    const int image_id = int(i) + 1;
    THROW_CHECK(im.keypoints.empty() || (im.keypoints.type() == CV_32F && im.keypoints.cols == 2),
                "keypoints of ", im.name);
    if (!shared || i == 0) {
      std::vector<double> params;
      int model;
      if (shared) {
        model = kPinhole;
        params = {camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5};
      } else {
        model = kSimpleRadial;
        params = {1.2 * std::max(im.size.width, im.size.height), 0.5 * im.size.width,
                  0.5 * im.size.height, 0.0};
      }
      sqlite3_bind_int64(cam, 1, image_id);
      sqlite3_bind_int(cam, 2, model);
      sqlite3_bind_int(cam, 3, im.size.width);
      sqlite3_bind_int(cam, 4, im.size.height);
      sqlite3_bind_blob(cam, 5, params.data(), int(params.size() * sizeof(double)),
                        SQLITE_TRANSIENT);
      sqlite3_bind_int(cam, 6, shared ? 1 : 0);
      db.Step(cam);
    }
    sqlite3_bind_int64(img, 1, image_id);
    sqlite3_bind_text(img, 2, im.name.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_int64(img, 3, shared ? 1 : image_id);
    db.Step(img);
    std::vector<float> xy(size_t(im.keypoints.rows) * 2);
    for (int k = 0; k < im.keypoints.rows; ++k) {
      xy[2 * k] = im.keypoints.at<float>(k, 0) + 0.5f;
      xy[2 * k + 1] = im.keypoints.at<float>(k, 1) + 0.5f;
    }
    sqlite3_bind_int64(kp, 1, image_id);
    sqlite3_bind_int(kp, 2, im.keypoints.rows);
    sqlite3_bind_int(kp, 3, 2);
    sqlite3_bind_blob(kp, 4, xy.data(), int(xy.size() * sizeof(float)), SQLITE_TRANSIENT);
    db.Step(kp);
    cv::Mat d8(0, 128, CV_8U);
    if (!im.descriptors.empty()) {
      THROW_CHECK(im.descriptors.rows == im.keypoints.rows &&
                      (im.descriptors.type() == CV_8U || im.descriptors.type() == CV_32F),
                  "descriptors of ", im.name, " must be [N,D] uint8 or float32");
      if (im.descriptors.type() == CV_8U)
        d8 = im.descriptors.clone();
      else
        im.descriptors.convertTo(d8, CV_8U, 127.5, 127.5);  // saturating round
    }
    sqlite3_bind_int64(desc, 1, image_id);
    sqlite3_bind_int(desc, 2, d8.rows);
    sqlite3_bind_int(desc, 3, d8.cols);
    sqlite3_bind_blob(desc, 4, d8.rows ? d8.ptr() : nullptr, int(d8.total() * d8.elemSize()),
                      SQLITE_TRANSIENT);
    db.Step(desc);
  }
  sqlite3_stmt* mt =
      db.Prepare("INSERT INTO matches (pair_id, rows, cols, data) VALUES (?, ?, 2, ?);");
  for (const auto& p : pairs) {
    THROW_CHECK(p.image0 != p.image1 && p.image0 >= 0 && p.image1 >= 0 &&
                    p.image0 < int(images.size()) && p.image1 < int(images.size()),
                "pair ", p.image0, "-", p.image1);
    const bool swap = p.image0 > p.image1;
    std::vector<uint32_t> data;
    for (const auto& [a, b] : p.matches) {
      data.push_back(uint32_t(swap ? b : a));
      data.push_back(uint32_t(swap ? a : b));
    }
    sqlite3_bind_int64(mt, 1, ColmapPairId(p.image0 + 1, p.image1 + 1));
    sqlite3_bind_int(mt, 2, int(p.matches.size()));
    sqlite3_bind_blob(mt, 3, data.data(), int(data.size() * sizeof(uint32_t)), SQLITE_TRANSIENT);
    db.Step(mt);
  }
  db.Exec("COMMIT;");
}

}  // namespace

void WriteColmapDatabase(const fs::path& path, const std::vector<SfmImage>& images,
                         const std::vector<SfmPairMatches>& pairs,
                         const ColmapCameraOptions& camera) {
  // Built under a temporary name and renamed: a failed or killed run leaves no half database.
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    WriteColmapDatabaseTo(tmp, images, pairs, camera);
  });
}

bool ColmapRunOptions::Check() const {
  if (executable.empty()) THROW_USER_ERROR("--colmap must not be empty");
  if (max_num_trials < 1) THROW_USER_ERROR("max_num_trials must be >= 1");
  if (init_min_num_inliers < 5) THROW_USER_ERROR("--init-min-inliers must be >= 5");
  if (!(min_inlier_ratio >= 0 && min_inlier_ratio < 1))
    THROW_USER_ERROR("min_inlier_ratio must be in [0, 1)");
  return true;
}

SfmStats ParseModelAnalyzer(const std::string& text) {
  SfmStats s;
  auto find = [&](const std::string& key, double* out) {
    const std::regex re(key + R"(:\s*([0-9.eE+-]+))");
    std::smatch m;
    if (std::regex_search(text, m, re)) {
      *out = std::stod(m[1]);
      return true;
    }
    return false;
  };
  double v = 0;
  if (find("Registered images", &v)) s.registered_images = int(v);
  if (find("\\bPoints", &v)) s.num_points = int(v);
  if (find("Observations", &v)) s.num_observations = int(v);
  if (find("Mean track length", &v)) s.mean_track_length = v;
  if (find("Mean reprojection error", &v)) s.mean_reprojection_error = v;
  return s;
}

bool ColmapAvailable(const std::string& executable) {
  const std::string cmd = Quote(executable) + " help > /dev/null 2>&1";
  const int rc = std::system(("QT_QPA_PLATFORM=offscreen " + cmd).c_str());
  return WIFEXITED(rc) && WEXITSTATUS(rc) == 0;
}

namespace {

void CheckColmap(const ColmapRunOptions& options) {
  options.Check();
  if (!ColmapAvailable(options.executable))
    THROW_USER_ERROR("colmap not found or not runnable ('", options.executable,
                     " help' failed); install it (apt-get install colmap) or pass --colmap");
}

// Runs `colmap <step> <args>` with its output in work_dir/logs/<step>.log; throws naming the
// step and the kept log on failure. Returns the log.
fs::path RunColmapStep(const fs::path& work_dir, const ColmapRunOptions& options,
                       const std::string& step, const std::string& args) {
  const fs::path log = work_dir / "logs" / (step + ".log");
  const int rc = RunLogged(Quote(options.executable) + " " + step + " " + args, log);
  // colmap 3.8's mapper exits with 1 when it finds no initial pair: that is a result (no
  // model, 0 registered images), not a failure of the tool.
  if (rc != 0 && step == "mapper" &&
      ReadFile(log).find("No good initial image pair found") != std::string::npos)
    return log;
  if (rc != 0)
    THROW_USER_ERROR("colmap ", step, " failed (exit ", rc, "); log kept in ", log.string(), ":",
                     LastLines(log, 8));
  return log;
}

}  // namespace

int CountVerifiedPairs(const fs::path& database) {
  Db db(database);
  sqlite3_stmt* st = db.Prepare("SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0;");
  int n = 0;
  if (sqlite3_step(st) == SQLITE_ROW) n = sqlite3_column_int(st, 0);
  return n;
}

int ImportAndVerifyMatches(const fs::path& work_dir, const std::vector<SfmImage>& images,
                           const std::vector<SfmPairMatches>& pairs,
                           const ColmapCameraOptions& camera, const ColmapRunOptions& options) {
  CheckColmap(options);
  fs::create_directories(work_dir);
  const fs::path db = work_dir / "database.db", pairs_txt = work_dir / "pairs.txt";
  WriteColmapDatabase(db, images, pairs, camera);
  std::string list;
  for (const auto& p : pairs) list += images[p.image0].name + " " + images[p.image1].name + "\n";
  WriteTextAtomically(pairs_txt, list);
  const std::string threads = std::to_string(options.num_threads);
  RunColmapStep(work_dir, options, "matches_importer",
                "--database_path " + Quote(db) + " --match_list_path " + Quote(pairs_txt) +
                    " --match_type pairs --SiftMatching.use_gpu 0 --SiftMatching.num_threads " +
                    threads + " --SiftMatching.max_num_trials " +
                    std::to_string(options.max_num_trials) + " --SiftMatching.min_inlier_ratio " +
                    std::to_string(options.min_inlier_ratio));
  return CountVerifiedPairs(db);
}

SfmStats RunColmapMapper(const fs::path& work_dir, const fs::path& image_dir, int num_images,
                         const ColmapRunOptions& options) {
  CheckColmap(options);
  const fs::path db = work_dir / "database.db", logs = work_dir / "logs",
                 sparse = work_dir / "sparse";
  CheckFileExists(db, "COLMAP database");
  fs::remove_all(sparse);
  fs::create_directories(sparse);
  const std::string threads = std::to_string(options.num_threads);
  const fs::path mapper_log = RunColmapStep(
      work_dir, options, "mapper",
      "--database_path " + Quote(db) + " --image_path " + Quote(image_dir) + " --output_path " +
          Quote(sparse) + " --Mapper.num_threads " + threads + " --Mapper.init_min_num_inliers " +
          std::to_string(options.init_min_num_inliers));
  SfmStats best;
  int num_models = 0;
  std::vector<fs::path> models;
  for (const auto& e : fs::directory_iterator(sparse))
    if (e.is_directory()) models.push_back(e.path());
  std::sort(models.begin(), models.end());
  for (const auto& m : models) {
    ++num_models;
    const fs::path log = RunColmapStep(work_dir, options, "model_analyzer", "--path " + Quote(m));
    const fs::path kept = logs / ("model_analyzer_" + m.filename().string() + ".log");
    fs::rename(log, kept);
    SfmStats s = ParseModelAnalyzer(ReadFile(kept));
    if (s.registered_images > best.registered_images ||
        (s.registered_images == best.registered_images && s.num_points > best.num_points))
      best = s;
  }
  best.num_images = num_images;
  best.num_models = num_models;
  if (num_models == 0) LogWarn("colmap mapper produced no model; see " + mapper_log.string());
  return best;
}

SfmStats RunColmapSfm(const fs::path& work_dir, const fs::path& image_dir,
                      const std::vector<SfmImage>& images, const std::vector<SfmPairMatches>& pairs,
                      const ColmapCameraOptions& camera, const ColmapRunOptions& options) {
  ImportAndVerifyMatches(work_dir, images, pairs, camera, options);
  return RunColmapMapper(work_dir, image_dir, int(images.size()), options);
}

}  // namespace traqpoint
