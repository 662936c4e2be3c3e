// `traqpoint track`: frames -> extractor -> Tracker (as `eval vo`) -> tracks.h5, PNGs, video.
#include "traqpoint/eval/track_sequence.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "traqpoint/eval/vo_benchmark.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/plot.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

bool TrackSequenceOptions::Check() const {
  extractor.Check();
  tracker.Check();
  if (input.empty()) THROW_USER_ERROR("track: an input folder or video file is required");
  if (max_frames < 0) THROW_USER_ERROR("--max-frames must be >= 0, got ", max_frames);
  if (step < 1) THROW_USER_ERROR("--step must be >= 1, got ", step);
  if (strip_frames < 1 || strip_frames > 16)
    THROW_USER_ERROR("--strip-frames must be in [1, 16], got ", strip_frames);
  if (output.empty()) THROW_USER_ERROR("--output must name a tracks .h5 file");
  if (!video.empty()) {
    std::string ext = video.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext != ".avi" && ext != ".mp4")
      THROW_USER_ERROR("--video must end in .avi (MJPG) or .mp4 (mp4v), got ", video.string());
  }
  return true;
}

bool IsVideoFile(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  for (const char* e : {".mp4", ".avi", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv"})
    if (ext == e) return true;
  return false;
}

namespace {

// Frames of a folder / list file (CollectImages) or of a video, every `step`-th, at most
// `max_frames` (0 = all).
class FrameReader {
 public:
  FrameReader(const fs::path& input, int step, int max_frames)
      : input_(input), step_(step), max_frames_(max_frames) {
    if (!fs::exists(input)) THROW_USER_ERROR("track: input not found: ", input.string());
    if (fs::is_regular_file(input) && IsVideoFile(input)) {
      video_ = std::make_unique<cv::VideoCapture>(input.string());
      if (!video_->isOpened())
        THROW_USER_ERROR("track: cannot open video ", input.string(),
                         " (OpenCV's video I/O has no backend for it)");
      const double n = video_->get(cv::CAP_PROP_FRAME_COUNT);
      expected_ = n > 0 ? int((int64_t(n) + step - 1) / step) : 0;
    } else {
      images_ = CollectImages(input);
      expected_ = int((images_.size() + step - 1) / step);
    }
    if (max_frames_ > 0 && (expected_ == 0 || expected_ > max_frames_)) expected_ = max_frames_;
  }

  // False at the end. Throws naming the file of an unreadable frame.
  bool Next(cv::Mat* frame, std::string* name) {
    if (max_frames_ > 0 && produced_ >= max_frames_) return false;
    if (video_) {
      while (true) {
        cv::Mat f;
        if (!video_->read(f) || f.empty()) return false;
        const int64_t index = source_index_++;
        if (index % step_) continue;
        *frame = f;
        *name = "frame_" + std::to_string(index);
        break;
      }
    } else {
      const size_t i = size_t(produced_) * step_;
      if (i >= images_.size()) return false;
      *frame = ReadImage(images_[i].path);
      *name = images_[i].name;
    }
    ++produced_;
    return true;
  }

  int expected() const { return expected_; }  // 0 when a video does not say

 private:
  fs::path input_;
  int step_, max_frames_;
  std::vector<ImageEntry> images_;
  std::unique_ptr<cv::VideoCapture> video_;
  int64_t source_index_ = 0;
  int produced_ = 0, expected_ = 0;
};

// A video written to a temporary file next to `path` (same extension, so that the container
// is chosen by it) and renamed over `path` by Finish(); removed when not finished.
class AtomicVideo {
 public:
  explicit AtomicVideo(fs::path path) : path_(std::move(path)) {
    tmp_ = path_.parent_path() /
           (path_.stem().string() + ".tmp." + std::to_string(::getpid()) +
            path_.extension().string());
    RegisterTempFile(tmp_);
  }
  ~AtomicVideo() {
    if (writer_.isOpened()) writer_.release();
    std::error_code ec;
    if (!finished_) fs::remove(tmp_, ec);
    UnregisterTempFile(tmp_);
  }
  void Write(const cv::Mat& frame) {
    if (!writer_.isOpened()) {
      if (path_.has_parent_path()) fs::create_directories(path_.parent_path());
      std::string ext = path_.extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      const int fourcc = ext == ".mp4" ? cv::VideoWriter::fourcc('m', 'p', '4', 'v')
                                       : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
      size_ = frame.size();
      if (!writer_.open(tmp_.string(), fourcc, 10.0, size_, true))
        THROW_USER_ERROR("--video: OpenCV cannot write ", path_.string());
    }
    cv::Mat f = frame;
    if (f.size() != size_) cv::resize(frame, f, size_);  // frames of a folder may differ
    writer_.write(f);
  }
  void Finish() {
    if (!writer_.isOpened()) return;
    writer_.release();
    fs::rename(tmp_, path_);
    finished_ = true;
  }

 private:
  fs::path path_, tmp_;
  cv::VideoWriter writer_;
  cv::Size size_;
  bool finished_ = false;
};

std::vector<int> EvenlySpaced(int count, int n) {
  std::vector<int> out;
  if (n <= 0) return out;
  for (int k = 0; k < count; ++k) {
    const int i = count == 1 ? n - 1 : int(std::lround(double(k) * (n - 1) / (count - 1)));
    if (out.empty() || out.back() != i) out.push_back(i);
  }
  return out;
}

fs::path WithSuffix(const fs::path& p, const std::string& suffix) {
  return p.parent_path() / (p.stem().string() + suffix);
}

}  // namespace

TrackSet ToTrackSet(const Tracker& tracker, const std::vector<std::string>& frame_names,
                    const std::string& method) {
  TrackSet set;
  set.frame_names = frame_names;
  set.method = method;
  set.aktl = tracker.Aktl();
  const auto& tracks = tracker.tracks();
  int64_t m = 0;
  for (const auto& t : tracks) m += t.length();
  set.frames.reserve(m);
  set.keypoints.create(int(m), 2, CV_32F);
  int row = 0;
  std::vector<cv::Mat> desc;
  for (size_t i = 0; i < tracks.size(); ++i) {
    for (const auto& o : tracks[i].observations) {
      set.frames.push_back(o.frame);
      set.keypoints.at<float>(row, 0) = o.xy.x;
      set.keypoints.at<float>(row, 1) = o.xy.y;
      ++row;
    }
    set.offsets.push_back(row);
    desc.push_back(tracker.last_descriptor(int(i)));
  }
  if (!desc.empty()) {
    cv::vconcat(desc, set.descriptors);
  } else {
    set.descriptors.create(0, 0, CV_32F);
  }
  return set;
}

cv::Mat TrackStrip(const std::vector<cv::Mat>& drawings, const std::vector<int>& frame_indices) {
  THROW_CHECK(!drawings.empty() && drawings.size() == frame_indices.size(),
              "TrackStrip needs one frame index per drawing");
  const bool wide = drawings[0].cols >= drawings[0].rows;
  const int cell_w = std::min(drawings[0].cols, wide ? 1600 : 1600 / int(drawings.size()));
  std::vector<cv::Mat> cells;
  for (size_t i = 0; i < drawings.size(); ++i) {
    cv::Mat c;
    const double s = double(cell_w) / drawings[i].cols;
    cv::resize(drawings[i], c, cv::Size(cell_w, std::max(1, int(std::lround(drawings[i].rows * s)))),
               0, 0, cv::INTER_AREA);
    if (c.channels() == 1) cv::cvtColor(c, c, cv::COLOR_GRAY2BGR);
    cv::putText(c, "frame " + std::to_string(frame_indices[i]), {c.cols - 110, 20},
                cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    cells.push_back(c);
  }
  // Cells of one strip share the first cell's height (frames of a folder may differ).
  for (auto& c : cells)
    if (c.rows != cells[0].rows) cv::resize(c, c, cells[0].size());
  cv::Mat out;
  if (wide) {
    cv::vconcat(cells, out);
  } else {
    cv::hconcat(cells, out);
  }
  return out;
}

TrackSequenceSummary TrackSequence(const TrackSequenceOptions& o) {
  o.Check();
  FrameReader reader(o.input, o.step, o.max_frames);
  auto extractor = CreateExtractor(o.extractor);
  Tracker tracker(o.tracker);
  std::vector<int> strip_at = EvenlySpaced(o.strip_frames, reader.expected());
  std::unique_ptr<AtomicVideo> video;
  if (!o.video.empty()) video = std::make_unique<AtomicVideo>(o.video);

  std::vector<std::string> names;
  std::vector<cv::Mat> drawings;
  std::vector<int> drawn_at;
  cv::Mat frame, last_frame;
  std::string name;
  double keypoints = 0;
  ProgressBar bar("track " + extractor->name(), std::max(1, reader.expected()), "frames");
  while (reader.Next(&frame, &name)) {
    const int t = int(names.size());
    const Features f = extractor->Extract(frame);
    keypoints += f.size();
    tracker.AddFrame(f.keypoints, f.descriptors);
    names.push_back(name);
    const bool in_strip = std::find(strip_at.begin(), strip_at.end(), t) != strip_at.end();
    if (video || in_strip) {
      const cv::Mat d = DrawTracks(frame, tracker.tracks(), t);
      if (video) video->Write(d);
      if (in_strip) {
        drawings.push_back(d);
        drawn_at.push_back(t);
      }
    }
    last_frame = frame;
    bar.SetPostfix("aktl " + std::to_string(tracker.Aktl()).substr(0, 5));
    bar.Tick();
  }
  bar.Finish();
  const int n = int(names.size());
  if (n < 2)
    THROW_USER_ERROR("track: ", o.input.string(), " has ", n, " frame",
                     n == 1 ? "" : "s", "; tracking needs at least 2");
  // The last frame always closes the strip (a video's frame count is only an estimate).
  if (drawn_at.empty() || drawn_at.back() != n - 1) {
    if (int(drawings.size()) >= o.strip_frames) {
      drawings.pop_back();
      drawn_at.pop_back();
    }
    drawings.push_back(DrawTracks(last_frame, tracker.tracks(), n - 1));
    drawn_at.push_back(n - 1);
  }

  TrackSequenceSummary s;
  s.num_frames = n;
  s.aktl = tracker.Aktl();
  s.mean_track_length = tracker.MeanTrackLength();
  s.histogram = tracker.LengthHistogram();
  s.mean_keypoints = keypoints / n;
  for (const auto& t : tracker.tracks()) {
    if (t.length() >= 2) ++s.num_tracks;
    s.max_track_length = std::max(s.max_track_length, t.length());
  }
  const TrackSet set = ToTrackSet(tracker, names, extractor->name());
  WriteFileAtomically(o.output, [&](const fs::path& tmp) { WriteTracksFile(tmp, set); });
  s.output = o.output;
  s.strip = o.strip.empty() ? WithSuffix(o.output, ".png") : o.strip;
  WriteImageAtomically(s.strip, TrackStrip(drawings, drawn_at));
  s.lengths_plot = WithSuffix(s.strip, "_lengths.png");
  std::vector<std::string> cats;
  std::vector<double> vals;
  for (size_t L = 1; L < s.histogram.size(); ++L) {
    cats.push_back(std::to_string(L));
    vals.push_back(s.histogram[L]);
  }
  PlotBars(s.lengths_plot, "Track lengths " + extractor->name(), "tracks", cats,
           {{extractor->name(), vals}});
  if (video) {
    video->Finish();
    s.video = o.video;
  }
  return s;
}

}  // namespace traqpoint
