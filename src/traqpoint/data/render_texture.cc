// Photo discovery, licence look-up and mip-mapped texture sampling for the scene renderer.
#include "traqpoint/data/render_texture.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

bool IsPhotoFile(const fs::path& p, bool allow_png) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".jpg" || ext == ".jpeg" || (allow_png && ext == ".png");
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// DEP-5 "Files:" patterns use '*' wildcards; we match them against the end of the path.
bool GlobMatch(const std::string& pattern, const std::string& text) {
  size_t p = 0, t = 0, star = std::string::npos, mark = 0;
  while (t < text.size()) {
    if (p < pattern.size() && (pattern[p] == text[t] || pattern[p] == '?')) {
      ++p;
      ++t;
    } else if (p < pattern.size() && pattern[p] == '*') {
      star = p++;
      mark = t;
    } else if (star != std::string::npos) {
      p = star + 1;
      t = ++mark;
    } else {
      return false;
    }
  }
  while (p < pattern.size() && pattern[p] == '*') ++p;
  return p == pattern.size();
}

// True when the path ends with a component sequence matching `pattern` ("nature/Wood.jpg"
// or "16.04/Wood.jpg" whose first component is a source-tree folder we cannot see).
bool PatternMatchesPath(const std::string& pattern, const fs::path& path) {
  const std::string full = path.generic_string();
  // Try the pattern against every suffix of the path that starts at a component.
  for (size_t pos = 0; pos != std::string::npos; pos = full.find('/', pos + 1)) {
    const std::string suffix = full.substr(pos == 0 && full[0] != '/' ? 0 : pos + 1);
    if (GlobMatch(pattern, suffix)) return true;
  }
  // Lomiri names files "16.04/<name>" but installs them flat: match the file name alone.
  const auto slash = pattern.rfind('/');
  if (slash != std::string::npos && pattern.find('*') == std::string::npos) {
    return GlobMatch(pattern.substr(slash + 1), path.filename().string());
  }
  return false;
}

}  // namespace

const std::vector<PhotoSource>& KnownPhotoSources() {
  static const std::vector<PhotoSource> sources = {
      {"lomiri-wallpapers-16.04", {}, ""},
      {"mate-backgrounds", {"/backgrounds/mate/nature/"}, ""},
      {"lomiri-wallpapers-20.04", {"/Kleiber_by_Lukas_Baubkus.jpg"}, ""},
      {"plasma-workspace-wallpapers",
       {"/BytheWater/contents/images/2560x1600.jpg", "/ColdRipple/contents/images/2560x1600.jpg",
        "/ColorfulCups/contents/images/2560x1600.jpg",
        "/DarkestHour/contents/images/2560x1600.jpg",
        "/EveningGlow/contents/images/2560x1600.jpg",
        "/FallenLeaf/contents/images/2560x1600.jpg", "/Grey/contents/images/2560x1600.jpg",
        "/Kite/contents/images/2560x1600.jpg", "/OneStandsOut/contents/images/2560x1600.jpg",
        "/Path/contents/images/2560x1600.jpg", "/summer_1am/contents/images/2560x1600.jpg"},
       ""},
      {"lxqt-themes",
       {"/wallpapers/Butterfly-Kenneth-Wimer.jpg", "/wallpapers/after-the-rain.jpg",
        "/wallpapers/fog.jpg", "/wallpapers/this-is-not-windows.jpg", "/wallpapers/Valendas.png",
        "/wallpapers/appleflower.png", "/wallpapers/beam.png", "/wallpapers/butterfly.png",
        "/wallpapers/cloud.png", "/wallpapers/drop.png", "/wallpapers/flowers.png"},
       ""},
      {"tuxpaint-data", {"/usr/share/tuxpaint/templates/"}, ""},
      {"tuxtype-data", {"/tuxtype/images/kcas", "/tuxtype/images/backgrounds/"},
       "public-domain (upstream README: US government / gimp-savvy photo archives); package GPL-2"},
      {"palapeli-data", {"/palapeli/collection/"}, ""},
      {"scribus-template",
       {"/templates/br2/brightness.jpg", "/templates/br2/halfmoon.jpg", "/templates/br2/moon.jpg",
        "/templates/br2/nature.jpg", "/templates/br2/sunset.jpg", "/templates/cal2/moon.jpg",
        "/templates/menu2/pizza.jpg"},
       "public-domain (Riku Leino, per the package's copyright file)"},
      {"sddm-theme-maldives", {"/themes/maldives/background.jpg"}, ""},
      {"endless-sky-data", {"/endless-sky/images/land/"}, ""},
  };
  return sources;
}

std::vector<std::string> KnownPhotoPackages() {
  std::vector<std::string> names;
  for (const auto& s : KnownPhotoSources()) names.push_back(s.package);
  return names;
}

std::vector<std::string> BasePhotoPackages() {
  return {"lomiri-wallpapers-16.04", "mate-backgrounds"};
}

bool PhotoLibraryOptions::Check() const { return !packages.empty() || !extra_dirs.empty(); }

void LookUpLicense(const fs::path& copyright_file, PhotoInfo* photo) {
  std::ifstream in(copyright_file);
  if (!in) return;
  // Parse stanzas: blank-line separated; fields may continue on indented lines. DEP-5: when
  // several Files: patterns match, the last stanza wins ("Files: *" first, exceptions after).
  std::vector<std::string> files;
  std::string copyright, license, field, line;
  auto finish_stanza = [&]() {
    for (const auto& f : files) {
      if (PatternMatchesPath(f, photo->path)) {
        photo->copyright = copyright;
        photo->license = license;
        break;
      }
    }
    files.clear();
    copyright.clear();
    license.clear();
    field.clear();
  };
  while (std::getline(in, line)) {
    if (Trim(line).empty()) {
      finish_stanza();
      continue;
    }
    const bool continuation = line[0] == ' ' || line[0] == '\t';
    std::string value;
    if (!continuation) {
      const auto colon = line.find(':');
      if (colon == std::string::npos) continue;
      field = line.substr(0, colon);
      value = Trim(line.substr(colon + 1));
    } else {
      value = Trim(line);
    }
    if (field == "Files") {
      std::istringstream ss(value);
      std::string f;
      while (ss >> f) files.push_back(f);
    } else if (field == "Copyright") {
      if (!value.empty()) copyright += (copyright.empty() ? "" : "; ") + value;
    } else if (field == "License" && !continuation) {
      license = value;
    }
  }
  finish_stanza();
}

std::vector<PhotoInfo> FindPhotos(const PhotoLibraryOptions& options) {
  THROW_CHECK(options.Check());
  std::vector<PhotoInfo> photos;
  for (const auto& pkg : options.packages) {
    const fs::path list = fs::path("/var/lib/dpkg/info") / (pkg + ".list");
    std::ifstream in(list);
    if (!in) continue;  // package not installed
    const PhotoSource* source = nullptr;
    for (const auto& s : KnownPhotoSources()) {
      if (s.package == pkg) source = &s;
    }
    const fs::path copyright = fs::path("/usr/share/doc") / pkg / "copyright";
    std::string line;
    while (std::getline(in, line)) {
      const fs::path p = Trim(line);
      if (!IsPhotoFile(p, /*allow_png=*/true)) continue;
      bool skip = false;
      for (const auto& ex : options.exclude) skip = skip || line.find(ex) != std::string::npos;
      if (source != nullptr && !source->include.empty()) {
        bool included = false;
        for (const auto& in_frag : source->include) {
          included = included || line.find(in_frag) != std::string::npos;
        }
        skip = skip || !included;
      } else {
        skip = skip || line.find("/usr/share/doc/") != std::string::npos ||
               line.find("/usr/share/icons/") != std::string::npos;
      }
      // Symlinks (plasma links one photo under a dozen names) would count one photo many times.
      std::error_code ec;
      if (skip || fs::is_symlink(p, ec) || !fs::is_regular_file(p, ec)) continue;
      PhotoInfo info;
      info.path = p;
      info.package = pkg;
      LookUpLicense(copyright, &info);
      if (info.license.empty() && source != nullptr) info.license = source->license_fallback;
      photos.push_back(std::move(info));
    }
  }
  for (const auto& dir : options.extra_dirs) {
    if (!fs::is_directory(dir)) THROW_USER_ERROR("photo folder not found: ", dir.string());
    for (const auto& entry : fs::directory_iterator(dir)) {
      if (!entry.is_regular_file() || !IsPhotoFile(entry.path(), true)) continue;
      PhotoInfo info;
      info.path = entry.path();
      photos.push_back(std::move(info));
    }
  }
  std::sort(photos.begin(), photos.end(),
            [](const PhotoInfo& a, const PhotoInfo& b) { return a.path < b.path; });
  photos.erase(std::unique(photos.begin(), photos.end(),
                           [](const PhotoInfo& a, const PhotoInfo& b) {
                             return a.path == b.path;
                           }),
               photos.end());
  if (photos.empty()) {
    std::string pkgs;
    for (const auto& p : options.packages) pkgs += " " + p;
    THROW_USER_ERROR("no photographs found for the scene generator: install the Debian "
                     "packages (apt-get install",
                     pkgs, ") or pass a folder of photos");
  }
  return photos;
}

cv::Mat LoadPhoto(const fs::path& path, int max_side) {
  CheckFileExists(path, "photo");
  int flag = cv::IMREAD_COLOR;
  cv::Mat img;
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (max_side > 0 && (ext == ".jpg" || ext == ".jpeg")) {
    // libjpeg decodes at 1/2, 1/4, 1/8 for a fraction of the cost: pick the strongest
    // reduction that keeps the long side >= max_side. Peek at the size first.
    const cv::Mat probe = cv::imread(path.string(), cv::IMREAD_REDUCED_COLOR_8);
    if (!probe.empty()) {
      const int long8 = std::max(probe.cols, probe.rows);
      if (long8 >= max_side) {
        flag = cv::IMREAD_REDUCED_COLOR_8;
      } else if (long8 * 2 >= max_side) {
        flag = cv::IMREAD_REDUCED_COLOR_4;
      } else if (long8 * 4 >= max_side) {
        flag = cv::IMREAD_REDUCED_COLOR_2;
      }
      if (flag == cv::IMREAD_REDUCED_COLOR_8) img = probe;
    }
  }
  if (img.empty()) img = cv::imread(path.string(), flag);
  if (img.empty()) THROW_USER_ERROR("cannot decode image: ", path.string());
  const int long_side = std::max(img.cols, img.rows);
  if (max_side > 0 && long_side > max_side) {
    const double s = double(max_side) / long_side;
    cv::Mat small;
    cv::resize(img, small, cv::Size(), s, s, cv::INTER_AREA);
    img = small;
  }
  return img;
}

MipTexture::MipTexture(const cv::Mat& image) {
  THROW_CHECK_EQ(image.type(), CV_8UC3);
  THROW_CHECK(!image.empty());
  levels_.push_back(image.clone());
  while (std::min(levels_.back().cols, levels_.back().rows) >= 8) {
    cv::Mat next;
    // pyrDown = Gaussian prefilter + decimation: the prefilter is what stops aliasing.
    cv::pyrDown(levels_.back(), next);
    levels_.push_back(next);
  }
}

namespace {
// Mirrored repeat of an integer texel index into [0, n).
inline int Mirror(int i, int n) {
  const int period = 2 * n;
  int m = i % period;
  if (m < 0) m += period;
  return m < n ? m : period - 1 - m;
}
}  // namespace

Eigen::Vector3f MipTexture::SampleLevel(int level, double u, double v) const {
  const cv::Mat& img = levels_[level];
  const double sx = double(img.cols) / levels_[0].cols;
  const double sy = double(img.rows) / levels_[0].rows;
  const double x = (u + 0.5) * sx - 0.5;
  const double y = (v + 0.5) * sy - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const float ax = float(x - fx), ay = float(y - fy);
  const int x0 = Mirror(int(fx), img.cols), x1 = Mirror(int(fx) + 1, img.cols);
  const int y0 = Mirror(int(fy), img.rows), y1 = Mirror(int(fy) + 1, img.rows);
  const uint8_t* r0 = img.ptr<uint8_t>(y0);
  const uint8_t* r1 = img.ptr<uint8_t>(y1);
  Eigen::Vector3f out;
  for (int c = 0; c < 3; ++c) {
    const float top = r0[3 * x0 + c] + ax * (r0[3 * x1 + c] - r0[3 * x0 + c]);
    const float bot = r1[3 * x0 + c] + ax * (r1[3 * x1 + c] - r1[3 * x0 + c]);
    out[c] = (top + ay * (bot - top)) * (1.0f / 255.0f);
  }
  return out;
}

Eigen::Vector3f MipTexture::Sample(double u, double v, double footprint) const {
  const double lod = footprint > 1.0 ? std::log2(footprint) : 0.0;
  const int top = num_levels() - 1;
  if (lod >= top) return SampleLevel(top, u, v);
  const int l0 = int(lod);
  const float a = float(lod - l0);
  if (a < 1e-3f) return SampleLevel(l0, u, v);
  return (1.0f - a) * SampleLevel(l0, u, v) + a * SampleLevel(l0 + 1, u, v);
}

std::shared_ptr<const MipTexture> LoadPhotoTexture(const fs::path& path, int max_side) {
  static std::mutex mutex;
  static std::map<std::pair<std::string, int>, std::shared_ptr<const MipTexture>> cache;
  const auto key = std::make_pair(path.string(), max_side);
  {
    std::lock_guard<std::mutex> lock(mutex);
    const auto it = cache.find(key);
    if (it != cache.end()) return it->second;
  }
  auto tex = std::make_shared<const MipTexture>(LoadPhoto(path, max_side));
  std::lock_guard<std::mutex> lock(mutex);
  return cache.emplace(key, tex).first->second;
}

}  // namespace traqpoint
