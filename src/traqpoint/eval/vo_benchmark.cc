// VO benchmark: extraction, tracking (AKTL), essential-matrix odometry with GT scale, plots.
#include "traqpoint/eval/vo_benchmark.h"

#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/data/readers.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/plot.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

bool VoBenchmarkOptions::Check() const {
  if (layout == "kitti") {
    if (kitti_root.empty()) {
      if (images.empty() || !fs::is_directory(images))
        THROW_USER_ERROR("--images must be a folder of KITTI frames: '", images.string(), "'");
      if (poses.empty() || !fs::exists(poses))
        THROW_USER_ERROR("--poses (KITTI poses file) not found: '", poses.string(), "'");
      if (calib.empty() && !(fx > 0 && fy > 0))
        THROW_USER_ERROR("KITTI intrinsics: give --calib FILE or --fx --fy --cx --cy");
    } else if (!fs::is_directory(kitti_root)) {
      THROW_USER_ERROR("--kitti-root not found: ", kitti_root.string());
    }
  } else if (layout == "tum") {
    if (!fs::is_directory(tum_root))
      THROW_USER_ERROR("--tum-root not found: '", tum_root.string(), "'");
  } else if (layout == "frames") {
    if (!fs::exists(frames)) THROW_USER_ERROR("--frames not found: '", frames.string(), "'");
  } else {
    THROW_USER_ERROR("--layout '", layout, "': expected kitti, tum or frames");
  }
  if (max_frames < 0 || max_frames == 1) THROW_USER_ERROR("--max-frames must be 0 or >= 2");
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  tracker.Check();
  vo.Check();
  return true;
}

Json VoBenchmarkOptions::ToJson() const {
  auto abs = [](const fs::path& p) { return p.empty() ? "" : fs::absolute(p).string(); };
  Json j{{"benchmark", "vo"},
              {"layout", layout},
              {"images", abs(images)},
              {"poses", abs(poses)},
              {"calib", abs(calib)},
              {"kitti_root", abs(kitti_root)},
              {"tum_root", abs(tum_root)},
              {"frames", abs(frames)},
              {"seq", seq},
              {"intrinsics", {fx, fy, cx, cy}},
              {"max_frames", max_frames},
              {"matcher", matcher},
              {"min_probability", DefaultMinProbability()},
              {"max_keypoints", max_keypoints},
              {"score_threshold", score_threshold},
              {"tracker",
               {{"max_displacement_px", tracker.max_displacement_px},
                {"min_cosine", tracker.min_cosine},
                {"max_missing_frames", tracker.max_missing_frames}}},
              {"vo",
               {{"ransac_threshold_px", vo.pose.ransac_threshold_px},
                {"ransac_confidence", vo.pose.confidence},
                {"min_inliers", vo.min_inliers}}}};
  AddRefineConfig(refine, &j);
  return j;
}

FrameList LoadVoSequence(const VoBenchmarkOptions& o) {
  FrameList fl;
  if (o.layout == "kitti") {
    KittiOptions ko;
    if (!o.kitti_root.empty()) {
      ko = KittiOdometryLayout(o.kitti_root, o.seq);
    } else {
      ko.image_dir = o.images;
      ko.poses_file = o.poses;
      ko.calib_file = o.calib;
      ko.fx = o.fx;
      ko.fy = o.fy;
      ko.cx = o.cx;
      ko.cy = o.cy;
    }
    fl = ReadKitti(ko);
  } else if (o.layout == "tum") {
    TumOptions to;
    to.require_depth = false;
    if (o.fx > 0) {
      to.fx = o.fx;
      to.fy = o.fy;
      to.cx = o.cx;
      to.cy = o.cy;
    }
    fl = ReadTum(o.tum_root, to);
  } else {
    fl = ReadFrameList(o.frames);
  }
  if (o.max_frames > 0 && int(fl.frames.size()) > o.max_frames) fl.frames.resize(o.max_frames);
  if (fl.frames.size() < 2) THROW_USER_ERROR("VO sequence has fewer than 2 frames with poses");
  return fl;
}

std::vector<CameraToWorld> CameraToWorldPoses(const FrameList& frames) {
  std::vector<CameraToWorld> out;
  for (const auto& f : frames.frames) {
    const Eigen::Matrix4d& T = f.cam_from_world;
    const cv::Matx33d R(T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2), T(2, 0), T(2, 1),
                        T(2, 2));
    const cv::Vec3d t(T(0, 3), T(1, 3), T(2, 3));
    out.push_back({R.t(), -(R.t() * t)});
  }
  return out;
}

cv::Mat DrawTracks(const cv::Mat& last_frame, const std::vector<Track>& tracks, int last_index) {
  cv::Mat img;
  if (last_frame.channels() == 1)
    cv::cvtColor(last_frame, img, cv::COLOR_GRAY2BGR);
  else
    img = last_frame.clone();
  img.convertTo(img, CV_8UC3, 0.6);  // darken so that the tracks stand out
  int max_len = 2;
  for (const auto& t : tracks)
    if (t.observations.back().frame == last_index) max_len = std::max(max_len, t.length());
  cv::Mat lut(1, 256, CV_8UC1);
  for (int i = 0; i < 256; ++i) lut.at<uchar>(i) = uchar(i);
  cv::Mat colours;
  cv::applyColorMap(lut, colours, cv::COLORMAP_JET);
  auto colour_of = [&](int len) {
    const int k = max_len > 2 ? int(std::lround(255.0 * (len - 2) / (max_len - 2))) : 255;
    const cv::Vec3b c = colours.at<cv::Vec3b>(0, std::clamp(k, 0, 255));
    return cv::Scalar(c[0], c[1], c[2]);
  };
  for (const auto& t : tracks) {
    if (t.observations.back().frame != last_index || t.length() < 2) continue;
    const cv::Scalar c = colour_of(t.length());
    for (size_t i = 1; i < t.observations.size(); ++i)
      cv::line(img, t.observations[i - 1].xy, t.observations[i].xy, c, 1, cv::LINE_AA);
    cv::circle(img, t.observations.back().xy, 2, c, cv::FILLED, cv::LINE_AA);
  }
  // Legend: colour bar from length 2 to max_len.
  const int bar_w = std::min(200, img.cols / 3), x0 = 10, y0 = 10;
  for (int i = 0; i < bar_w; ++i) {
    const cv::Vec3b c = colours.at<cv::Vec3b>(0, i * 255 / std::max(1, bar_w - 1));
    cv::line(img, {x0 + i, y0}, {x0 + i, y0 + 10}, cv::Scalar(c[0], c[1], c[2]));
  }
  cv::putText(img, "track length 2", {x0, y0 + 24}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  cv::putText(img, std::to_string(max_len), {x0 + bar_w - 16, y0 + 24}, cv::FONT_HERSHEY_SIMPLEX,
              0.4, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return img;
}

namespace {

void WritePngFile(const fs::path& path, const cv::Mat& img) {
  std::vector<uchar> buf;
  THROW_CHECK(cv::imencode(".png", img, buf));
  WriteTextAtomically(path, std::string(buf.begin(), buf.end()));
}

Json PosesToJson(const std::vector<CameraToWorld>& poses) {
  Json j = Json::array();
  for (const auto& p : poses) {
    Json row = Json::array();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) row.push_back(p.R(r, c));
      row.push_back(p.c[r]);
    }
    j.push_back(row);
  }
  return j;
}

std::vector<CameraToWorld> PosesFromJson(const Json& j) {
  std::vector<CameraToWorld> out;
  for (const auto& row : j) {
    CameraToWorld p;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) p.R(r, c) = row[4 * r + c].get<double>();
      p.c[r] = row[4 * r + 3].get<double>();
    }
    out.push_back(p);
  }
  return out;
}

// KITTI poses format: 12 numbers (row-major 3x4 camera-to-world) per line.
std::string KittiPosesText(const std::vector<CameraToWorld>& poses) {
  std::string s;
  char buf[64];
  for (const auto& p : poses) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        std::snprintf(buf, sizeof(buf), "%.6e%s", c < 3 ? p.R(r, c) : p.c[r],
                      r == 2 && c == 3 ? "\n" : " ");
        s += buf;
      }
    }
  }
  return s;
}

PlotSeries XzSeries(const std::string& name, const std::vector<CameraToWorld>& poses) {
  PlotSeries s{name, {}, {}};
  for (const auto& p : poses) {
    s.xs.push_back(p.c[0]);
    s.ys.push_back(p.c[2]);
  }
  return s;
}

}  // namespace

Json RunVoBenchmark(const VoBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  const FrameList seq = LoadVoSequence(options);
  const std::vector<CameraToWorld> gt = CameraToWorldPoses(seq);
  const Eigen::Matrix3d& Ke = seq.frames[0].K;
  const cv::Matx33d K(Ke(0, 0), Ke(0, 1), Ke(0, 2), Ke(1, 0), Ke(1, 1), Ke(1, 2), 0, 0, 1);
  const int n_frames = int(seq.frames.size());
  std::map<std::string, MetricRow> rows;
  std::vector<PlotSeries> all_traj = {XzSeries("GT", gt)};
  for (const auto& spec : options.methods) {
    const std::string name = MethodName(spec);
    Json method_config = config;
    method_config["method"] = spec;
    Json res;
    if (!LoadCachedResults(options.out, name, method_config, &res)) {
      ExtractorOptions eo;
      eo.max_keypoints = options.max_keypoints;
      options.refine.CopyDetectionOptionsTo(&eo);
      eo.score_threshold = options.score_threshold;
      Method method = CreateMethod(spec, eo, options.matcher);
      Tracker tracker(options.tracker);
      std::vector<std::pair<std::vector<cv::Point2d>, std::vector<cv::Point2d>>> matches;
      Features prev;
      cv::Mat last_image;
      double kpts = 0, nmatch = 0;
      ProgressBar bar("vo " + name, n_frames, "frames");
      for (int i = 0; i < n_frames; ++i) {
        const fs::path& ip = seq.frames[i].image;
        cv::Mat img = cv::imread(ip.string(), cv::IMREAD_COLOR);
        if (img.empty()) THROW_USER_ERROR("cannot read image ", ip.string());
        Features f = method.extractor->Extract(img);
        kpts += f.size();
        if (i > 0) {
          const Matches m = MatchAndRefine(method, prev, f, last_image, img, options.refine);
          MatchedPoints mp = GatherMatches(prev, f, m);
          nmatch += mp.pts0.size();
          matches.emplace_back(std::move(mp.pts0), std::move(mp.pts1));
        }
        tracker.AddFrame(f.keypoints, f.descriptors);
        prev = std::move(f);
        last_image = img;
        bar.Tick();
      }
      bar.Finish();
      const VoResult vo = RunMonoVo(matches, K, gt, options.vo);
      const TrajectoryErrors te = CompareTrajectories(vo.poses, gt);
      int max_len = 0;
      for (const auto& t : tracker.tracks()) max_len = std::max(max_len, t.length());
      res = {{"poses", PosesToJson(vo.poses)},
             {"position_errors", te.position_errors},
             {"rotation_errors_deg", te.rotation_errors_deg},
             {"step_inliers", vo.step_inliers},
             {"live_track_length", tracker.per_frame_live_length()},
             {"track_length_histogram", tracker.LengthHistogram()},
             {"metrics",
              {{"ate", te.ate},
               {"mte", te.mte},
               {"rot_err", te.rotation_error_deg},
               {"rel_rot_err", te.rel_rotation_error_deg},
               {"aktl", tracker.Aktl()},
               {"mean_track_len", tracker.MeanTrackLength()},
               {"max_track_len", max_len},
               {"num_keypoints", kpts / n_frames},
               {"num_matches", nmatch / (n_frames - 1)},
               {"failed_steps", vo.failed_steps},
               {"num_frames", n_frames}}}};
      const fs::path dir = options.out / name;
      PlotOptions po;
      po.equal_aspect = true;
      PlotLines(dir / "trajectory.png", "Trajectory (x-z) " + name, "x [m]", "z [m]",
                {XzSeries("GT", gt), XzSeries(name, vo.poses)}, po);
      WritePngFile(dir / "tracks.png", DrawTracks(last_image, tracker.tracks(), n_frames - 1));
      const auto hist = tracker.LengthHistogram();
      std::vector<std::string> cats;
      std::vector<double> vals;
      for (size_t L = 1; L < hist.size(); ++L) {
        cats.push_back(std::to_string(L));
        vals.push_back(hist[L]);
      }
      PlotBars(dir / "track_lengths.png", "Track lengths " + name, "tracks", cats, {{name, vals}});
      WriteTextAtomically(dir / "trajectory.txt", KittiPosesText(vo.poses));
      SaveCachedResults(options.out, name, method_config, res);
    } else {
      LogInfo("vo " + name + ": reusing cached results");
    }
    all_traj.push_back(XzSeries(name, PosesFromJson(res["poses"])));
    MetricRow row;
    for (auto it = res["metrics"].begin(); it != res["metrics"].end(); ++it)
      row[it.key()] = it.value().get<double>();
    rows[name] = row;
  }
  PlotOptions po;
  po.equal_aspect = true;
  PlotLines(options.out / "trajectories.png", "Trajectories (x-z plane)", "x [m]", "z [m]",
            all_traj, po);
  return WriteSummary(
      options.out, "Visual odometry (" + seq.name + ", " + std::to_string(n_frames) + " frames)",
      rows,
      {"ate", "mte", "rot_err", "rel_rot_err", "aktl", "mean_track_len", "max_track_len",
       "num_keypoints", "num_matches", "failed_steps", "num_frames"});
}

}  // namespace traqpoint
