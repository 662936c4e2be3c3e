// The fixed output contract of every extractor and matcher (torch-free).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace traqpoint {

// Keypoints of one image, in pixel coordinates of the image given to the extractor
// (x right, y down, pixel centres at integer coordinates, as OpenCV and hloc).
struct Features {
  cv::Mat keypoints;    // [N,2] CV_32F (x, y)
  cv::Mat scores;       // [N,1] CV_32F detection score (higher is better)
  cv::Mat descriptors;  // [N,D] CV_32F (L2-normalised rows) or CV_8U (binary, e.g. ORB)
  cv::Size image_size;  // width, height of the input image
  int size() const { return keypoints.rows; }
  bool binary() const { return descriptors.type() == CV_8U; }
};

// Matches from image 0 to image 1: matches0[i] = j, or -1 when keypoint i is unmatched.
struct Matches {
  std::vector<int> matches0;
  std::vector<float> scores0;  // confidence of matches0[i] (0 where unmatched)
  int num_matches() const {
    int n = 0;
    for (int m : matches0) n += m >= 0;
    return n;
  }
};

}  // namespace traqpoint
