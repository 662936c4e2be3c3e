// Consumer of an installed TraqPoint: extracts and matches two views of a synthetic scene
// with the shipped model (`auto`), through the library API and through cv::Feature2D, and
// checks the homography they give. Usage: consumer INSTALL_PREFIX
#include <traqpoint/traqpoint.h>

#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

namespace {

cv::Mat Scene(int w, int h) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(90, 120, 150));
  cv::RNG rng(7);
  for (int i = 0; i < 150; ++i) {
    const cv::Point p(rng.uniform(0, w), rng.uniform(0, h));
    const cv::Scalar c(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
    if (i % 2)
      cv::circle(img, p, rng.uniform(3, 15), c, -1);
    else
      cv::rectangle(img, p, p + cv::Point(rng.uniform(4, 25), rng.uniform(4, 25)), c, -1);
  }
  return img;
}

// Mean distance of the image corners mapped by the estimate and by the truth.
double CornerError(const cv::Mat& H, const cv::Matx33d& truth, cv::Size size) {
  if (H.empty()) return 1e9;
  std::vector<cv::Point2d> c{{0, 0}, {double(size.width), 0},
                             {double(size.width), double(size.height)}, {0, double(size.height)}},
      a, b;
  cv::perspectiveTransform(c, a, H);
  cv::perspectiveTransform(c, b, cv::Mat(truth));
  double e = 0;
  for (int i = 0; i < 4; ++i) e += cv::norm(a[i] - b[i]) / 4;
  return e;
}

int Fail(const std::string& what) {
  std::fprintf(stderr, "consumer: FAILED: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) return Fail("usage: consumer INSTALL_PREFIX");
  const std::string prefix = argv[1];
  std::printf("traqpoint %s, model auto = %s\n", traqpoint::Version(),
              traqpoint::ShippedModelPath().c_str());
  if (traqpoint::ShippedModelPath().string().rfind(prefix, 0) != 0) {
    return Fail("--model auto did not resolve to the installed model under " + prefix);
  }
  traqpoint::SetNumThreads(0);

  const cv::Mat image0 = Scene(320, 240);
  const cv::Matx33d truth(0.95, 0.05, 12, -0.04, 0.97, 8, 1e-4, -5e-5, 1);
  cv::Mat image1;
  cv::warpPerspective(image0, image1, cv::Mat(truth), image0.size(), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(90, 120, 150));

  // 1. The library API: extractor + TraqPoint's matcher.
  auto extractor = traqpoint::CreateExtractor({});  // model "auto"
  const traqpoint::Features f0 = extractor->Extract(image0);
  const traqpoint::Features f1 = extractor->Extract(image1);
  const traqpoint::Matches m =
      traqpoint::MatchDescriptors(f0.descriptors, f1.descriptors, traqpoint::MatcherOptions{});
  std::vector<cv::Point2f> p0, p1;
  for (int i = 0; i < f0.size(); ++i) {
    if (m.matches0[i] < 0) continue;
    p0.push_back(f0.keypoints.at<cv::Point2f>(i));
    p1.push_back(f1.keypoints.at<cv::Point2f>(m.matches0[i]));
  }
  std::printf("library:   %d / %d keypoints, %zu matches\n", f0.size(), f1.size(), p0.size());
  if (p0.size() < 30) return Fail("too few matches");
  const double e1 = CornerError(cv::findHomography(p0, p1, cv::RANSAC, 3.0), truth,
                                image0.size());
  std::printf("library:   homography corner error %.2f px\n", e1);
  if (e1 > 3.0) return Fail("library corner error above 3 px");

  // 1b. Match refinement through the installed API: image 1's matched points move.
  traqpoint::RefineOptions refine;
  refine.radius = 2;
  const cv::Mat refined1 =
      traqpoint::RefineMatchedKeypoints(*extractor, image1, f0, f1, m, refine);
  std::vector<cv::Point2f> r1;
  for (int i = 0; i < f0.size(); ++i)
    if (m.matches0[i] >= 0) r1.push_back(refined1.at<cv::Point2f>(m.matches0[i]));
  const double er = CornerError(cv::findHomography(p0, r1, cv::RANSAC, 3.0), truth,
                                image0.size());
  std::printf("refined:   homography corner error %.2f px\n", er);
  if (er > 3.0) return Fail("refined corner error above 3 px");

  // 2. The OpenCV drop-in: the code one writes for cv::SIFT::create().
  cv::Ptr<cv::Feature2D> feature = traqpoint::TraqPointFeature2D::create();
  std::vector<cv::KeyPoint> k0, k1;
  cv::Mat d0, d1;
  feature->detectAndCompute(image0, cv::noArray(), k0, d0);
  feature->detectAndCompute(image1, cv::noArray(), k1, d1);
  std::vector<cv::DMatch> matches;
  cv::BFMatcher(feature->defaultNorm(), /*crossCheck=*/true).match(d0, d1, matches);
  std::vector<cv::Point2f> q0, q1;
  for (const auto& mt : matches) {
    q0.push_back(k0[mt.queryIdx].pt);
    q1.push_back(k1[mt.trainIdx].pt);
  }
  const double e2 = CornerError(cv::findHomography(q0, q1, cv::RANSAC, 3.0), truth,
                                image0.size());
  std::printf("Feature2D: %zu matches, homography corner error %.2f px\n", matches.size(), e2);
  if (e2 > 3.0) return Fail("Feature2D corner error above 3 px");
  std::printf("consumer: OK\n");
  return 0;
}
