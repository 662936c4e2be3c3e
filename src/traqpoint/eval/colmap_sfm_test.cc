// Tests of the COLMAP database writer and of a real colmap run on a small generated scene.
#include "traqpoint/eval/colmap_sfm.h"
#include "traqpoint/eval/sfm_benchmark.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

// A ring of `n` cameras looking at a cloud of points; exact projections, matches for all
// pairs of images that see the same point. Keypoint order differs per image.
void MakeScene(int n, std::vector<SfmImage>* images, std::vector<SfmPairMatches>* pairs) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<cv::Vec3d> pts;
  for (int i = 0; i < 400; ++i) pts.emplace_back(2 * u(rng), 2 * u(rng), 2 * u(rng));
  const cv::Matx33d K(500, 0, 319.5, 0, 500, 239.5, 0, 0, 1);
  std::vector<std::vector<int>> kp_of_point(n, std::vector<int>(pts.size(), -1));
  for (int c = 0; c < n; ++c) {
    const double a = 0.25 * c;  // radians around the cloud
    const cv::Vec3d centre(8 * std::sin(a), 0.5 * u(rng), -8 * std::cos(a));
    // Camera z axis towards the origin, y down.
    const cv::Vec3d z = -centre / cv::norm(centre);
    const cv::Vec3d x = cv::normalize(cv::Vec3d(0, 1, 0).cross(z));
    const cv::Vec3d y = z.cross(x);
    const cv::Matx33d R(x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]);
    SfmImage im;
    im.name = "img" + std::to_string(c) + ".png";
    im.size = {640, 480};
    std::vector<int> order(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) order[i] = int(i);
    std::shuffle(order.begin(), order.end(), rng);
    im.keypoints = cv::Mat(0, 2, CV_32F);
    for (int i : order) {
      const cv::Vec3d X = R * (pts[i] - centre);
      const cv::Vec3d p = K * X;
      const float px = float(p[0] / p[2]), py = float(p[1] / p[2]);
      if (px < 0 || py < 0 || px > 639 || py > 479) continue;
      kp_of_point[c][i] = im.keypoints.rows;
      im.keypoints.push_back(cv::Mat(cv::Matx12f(px, py)));
    }
    images->push_back(im);
  }
  for (int a = 0; a < n; ++a)
    for (int b = a + 1; b < n; ++b) {
      SfmPairMatches pm{b, a, {}};  // reversed on purpose: the writer must reorder
      for (size_t i = 0; i < pts.size(); ++i)
        if (kp_of_point[a][i] >= 0 && kp_of_point[b][i] >= 0)
          pm.matches.emplace_back(kp_of_point[b][i], kp_of_point[a][i]);
      if (pm.matches.size() >= 30) pairs->push_back(pm);
    }
}

TEST(ColmapSfm, PairIdAndParse) {
  EXPECT_EQ(ColmapPairId(1, 2), 2147483647LL + 2);
  EXPECT_EQ(ColmapPairId(3, 2), 2147483647LL * 2 + 3);
  const SfmStats s = ParseModelAnalyzer(
      "I1214 Cameras: 6\nI1214 Images: 6\nI1214 Registered images: 5\nI1214 Points: 321\n"
      "I1214 Observations: 1500\nI1214 Mean track length: 4.672897\n"
      "I1214 Mean observations per image: 300\nI1214 Mean reprojection error: 0.53px\n");
  EXPECT_EQ(s.registered_images, 5);
  EXPECT_EQ(s.num_points, 321);
  EXPECT_EQ(s.num_observations, 1500);
  EXPECT_NEAR(s.mean_track_length, 4.672897, 1e-9);
  EXPECT_NEAR(s.mean_reprojection_error, 0.53, 1e-9);
}

TEST(ColmapSfm, DatabaseContents) {
  std::vector<SfmImage> images;
  std::vector<SfmPairMatches> pairs;
  MakeScene(4, &images, &pairs);
  const fs::path db = fs::temp_directory_path() / "traqpoint_colmap_db_test.db";
  WriteColmapDatabase(db, images, pairs);
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  auto count = [&](const char* sql) {
    sqlite3_stmt* st;
    sqlite3_prepare_v2(h, sql, -1, &st, nullptr);
    sqlite3_step(st);
    const int64_t v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return v;
  };
  EXPECT_EQ(count("SELECT COUNT(*) FROM images"), 4);
  EXPECT_EQ(count("SELECT COUNT(*) FROM cameras"), 4);
  EXPECT_EQ(count("SELECT COUNT(*) FROM matches"), int64_t(pairs.size()));
  EXPECT_EQ(count("SELECT rows FROM keypoints WHERE image_id = 1"), images[0].keypoints.rows);
  // The first pair was given as (image 1, image 0): stored under pair id (1, 2) with column 0
  // indexing image 1's (id 1 = images[0]) keypoints, shifted by +0.5 px.
  sqlite3_stmt* st;
  sqlite3_prepare_v2(h, "SELECT pair_id, data FROM matches ORDER BY pair_id LIMIT 1", -1, &st,
                     nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(st, 0), ColmapPairId(1, 2));
  const auto* m = static_cast<const uint32_t*>(sqlite3_column_blob(st, 1));
  EXPECT_EQ(m[0], uint32_t(pairs[0].matches[0].second));
  EXPECT_EQ(m[1], uint32_t(pairs[0].matches[0].first));
  sqlite3_finalize(st);
  sqlite3_prepare_v2(h, "SELECT data FROM keypoints WHERE image_id = 1", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  const auto* xy = static_cast<const float*>(sqlite3_column_blob(st, 0));
  EXPECT_FLOAT_EQ(xy[0], images[0].keypoints.at<float>(0, 0) + 0.5f);
  sqlite3_finalize(st);
  EXPECT_EQ(count("SELECT rows FROM descriptors WHERE image_id = 1"), 0);
  sqlite3_close(h);
  fs::remove(db);
}

TEST(ColmapSfm, DescriptorsAreStoredAsUint8) {
  std::vector<SfmImage> images;
  std::vector<SfmPairMatches> pairs;
  MakeScene(2, &images, &pairs);
  const int n = images[0].keypoints.rows;
  images[0].descriptors = cv::Mat(n, 4, CV_32F, cv::Scalar(0.0f));
  images[0].descriptors.at<float>(0, 0) = 1.0f;
  images[0].descriptors.at<float>(0, 1) = -1.0f;
  images[1].descriptors = cv::Mat(images[1].keypoints.rows, 32, CV_8U, cv::Scalar(200));
  const fs::path db = fs::temp_directory_path() / "traqpoint_colmap_desc_test.db";
  WriteColmapDatabase(db, images, pairs);
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  sqlite3_stmt* st;
  sqlite3_prepare_v2(h, "SELECT rows, cols, data FROM descriptors ORDER BY image_id", -1, &st,
                     nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), n);
  EXPECT_EQ(sqlite3_column_int(st, 1), 4);
  const auto* d = static_cast<const uint8_t*>(sqlite3_column_blob(st, 2));
  EXPECT_EQ(d[0], 255);  //  1 -> 255
  EXPECT_EQ(d[1], 0);    // -1 -> 0
  EXPECT_EQ(d[2], 128);  //  0 -> 127.5 rounded
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 1), 32);
  EXPECT_EQ(static_cast<const uint8_t*>(sqlite3_column_blob(st, 2))[5], 200);
  sqlite3_finalize(st);
  sqlite3_close(h);
  fs::remove(db);
  // Descriptors with another row count than the keypoints are refused.
  images[0].descriptors = cv::Mat(n + 1, 4, CV_32F);
  EXPECT_THROW(WriteColmapDatabase(db, images, pairs), std::exception);
}

TEST(ColmapSfm, GeneratedSceneRegistersAllImages) {
  if (!ColmapAvailable()) GTEST_SKIP() << "colmap is not installed: skipping the SfM run";
  std::vector<SfmImage> images;
  std::vector<SfmPairMatches> pairs;
  MakeScene(6, &images, &pairs);
  const fs::path work = fs::temp_directory_path() / "traqpoint_colmap_sfm_test";
  fs::remove_all(work);
  const fs::path image_dir = work / "images";
  fs::create_directories(image_dir);
  for (const auto& im : images)
    cv::imwrite((image_dir / im.name).string(), cv::Mat(im.size, CV_8UC3, cv::Scalar(128)));
  ColmapRunOptions ro;
  ro.num_threads = 2;
  const SfmStats s = RunColmapSfm(work / "run", image_dir, images, pairs, {}, ro);
  EXPECT_EQ(s.num_images, 6);
  EXPECT_EQ(s.registered_images, 6);
  EXPECT_GT(s.num_points, 300);
  EXPECT_GT(s.mean_track_length, 3.0);
  EXPECT_LT(s.mean_reprojection_error, 0.5);
  EXPECT_TRUE(fs::exists(work / "run" / "logs" / "mapper.log"));
  // A failing colmap names the step and keeps its log.
  ColmapRunOptions bad = ro;
  bad.executable = "/nonexistent/colmap";
  EXPECT_THROW(RunColmapSfm(work / "bad", image_dir, images, pairs, {}, bad), std::exception);
  fs::remove_all(work);
}

// Too few matches for colmap's initial pair is a result (no model), not an error.
TEST(ColmapSfm, NoInitialPairGivesAnEmptyResult) {
  if (!ColmapAvailable()) GTEST_SKIP() << "colmap is not installed: skipping the SfM run";
  std::vector<SfmImage> images;
  std::vector<SfmPairMatches> pairs;
  MakeScene(6, &images, &pairs);
  for (auto& p : pairs) p.matches.resize(std::min<size_t>(p.matches.size(), 20));
  const fs::path work = fs::temp_directory_path() / "traqpoint_colmap_noinit_test";
  fs::remove_all(work);
  fs::create_directories(work / "images");
  for (const auto& im : images)
    cv::imwrite((work / "images" / im.name).string(), cv::Mat(im.size, CV_8UC3, cv::Scalar(128)));
  ColmapRunOptions ro;
  ro.num_threads = 2;
  const SfmStats none = RunColmapSfm(work / "strict", work / "images", images, pairs, {}, ro);
  EXPECT_EQ(none.num_models, 0);
  EXPECT_EQ(none.registered_images, 0);
  EXPECT_TRUE(fs::exists(work / "strict" / "logs" / "mapper.log"));
  ro.init_min_num_inliers = 2;
  EXPECT_THROW(ro.Check(), std::exception);
  fs::remove_all(work);
}

TEST(SfmPairList, AllSequentialOrFromAFile) {
  const std::vector<std::string> names{"a.png", "b.png", "c.png", "d.png"};
  EXPECT_EQ(SfmPairList(names, {}).size(), 6u);
  const auto seq = SfmPairList(names, {}, 1);
  ASSERT_EQ(seq.size(), 3u);
  EXPECT_EQ(seq[2], std::make_pair(2, 3));
  EXPECT_EQ(SfmPairList(names, {}, 2).size(), 5u);
  const fs::path f = fs::temp_directory_path() / "traqpoint_sfm_pairs_test.txt";
  std::ofstream(f) << "# comment\nd.png a.png\n\nb.png b.png\n";
  const auto from_file = SfmPairList(names, f);
  ASSERT_EQ(from_file.size(), 1u);  // a self-pair is skipped
  EXPECT_EQ(from_file[0], std::make_pair(3, 0));
  std::ofstream(f) << "a.png e.png\n";
  try {
    SfmPairList(names, f);
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("traqpoint_sfm_pairs_test.txt:1"), std::string::npos)
        << e.what();
  }
  fs::remove(f);
}

}  // namespace
}  // namespace traqpoint
