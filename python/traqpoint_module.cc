// `import traqpoint`: the extractor, the matchers and the features.h5 reader for Python.
//
//   import traqpoint
//   ex = traqpoint.Extractor(model="auto")
//   f0, f1 = ex.extract(img0), ex.extract(img1)      # HxW or HxWx3 uint8 numpy arrays (RGB)
//   m = traqpoint.match(f0, f1)                       # {"matches0": [N0] int32, "scores0"}
//
// Arrays are copied in and out; the GIL is released while the network runs. Errors are
// traqpoint.Error (a RuntimeError) or ValueError for a bad argument, with the library's text.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "traqpoint/traqpoint.h"
#include "traqpoint/util/check.h"

namespace py = pybind11;

namespace traqpoint {
namespace {

template <typename T>
py::array_t<T> MatToArray(const cv::Mat& m, int rows, int cols, bool vector) {
  std::vector<py::ssize_t> shape = vector ? std::vector<py::ssize_t>{rows}
                                          : std::vector<py::ssize_t>{rows, cols};
  py::array_t<T> out(shape);
  if (rows * cols > 0) {
    THROW_CHECK(m.isContinuous() && m.elemSize() == sizeof(T), "unexpected matrix layout");
    std::memcpy(out.mutable_data(), m.ptr<T>(), size_t(rows) * cols * sizeof(T));
  }
  return out;
}

py::dict FeaturesToDict(const Features& f) {
  const int n = f.keypoints.rows;
  py::dict d;
  d["keypoints"] = MatToArray<float>(f.keypoints, n, 2, false);
  d["scores"] = MatToArray<float>(f.scores, n, 1, true);
  const int dim = f.descriptors.cols;
  if (f.binary()) {
    d["descriptors"] = MatToArray<uint8_t>(f.descriptors, n, dim, false);
  } else {
    d["descriptors"] = MatToArray<float>(f.descriptors, n, dim, false);
  }
  d["image_size"] = py::make_tuple(f.image_size.width, f.image_size.height);
  return d;
}

// HxW, HxWx1, HxWx3 (RGB or BGR) or HxWx4 uint8 -> an 8-bit BGR or gray cv::Mat (copied).
cv::Mat ArrayToImage(const py::array& array, const std::string& color) {
  if (color != "rgb" && color != "bgr") {
    throw py::value_error("color must be 'rgb' or 'bgr', got '" + color + "'");
  }
  if (!py::dtype::of<uint8_t>().is(array.dtype())) {
    throw py::value_error("image must be a uint8 array, got dtype " +
                          std::string(py::str(array.dtype())));
  }
  const int nd = int(array.ndim());
  const int channels = nd == 2 ? 1 : nd == 3 ? int(array.shape(2)) : 0;
  if (channels != 1 && channels != 3 && channels != 4) {
    std::string shape;
    for (int i = 0; i < nd; ++i) shape += (i ? "x" : "") + std::to_string(array.shape(i));
    throw py::value_error("image must be HxW, HxWx3 or HxWx4, got shape " +
                          (shape.empty() ? std::string("()") : shape));
  }
  const int h = int(array.shape(0)), w = int(array.shape(1));
  if (h == 0 || w == 0) throw py::value_error("image is empty (0 pixels)");
  auto c = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(array);
  const cv::Mat view(h, w, CV_8UC(channels), const_cast<uint8_t*>(c.data()));
  cv::Mat image;
  if (channels == 1) {
    image = view.clone();
  } else if (color == "rgb") {
    cv::cvtColor(view, image, channels == 3 ? cv::COLOR_RGB2BGR : cv::COLOR_RGBA2BGRA);
  } else {
    image = view.clone();
  }
  return image;
}

cv::Mat ArrayToDescriptors(const py::array& array, const char* which) {
  if (array.ndim() != 2) {
    throw py::value_error(std::string(which) + " must be an [N,D] array");
  }
  const int n = int(array.shape(0)), d = int(array.shape(1));
  if (py::dtype::of<uint8_t>().is(array.dtype())) {
    auto c = py::array_t<uint8_t, py::array::c_style>::ensure(array);
    return cv::Mat(n, d, CV_8U, const_cast<uint8_t*>(c.data())).clone();
  }
  auto c = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(array);
  return cv::Mat(n, d, CV_32F, const_cast<float*>(c.data())).clone();
}

py::array DescriptorsOf(const py::object& obj, const char* which) {
  if (py::isinstance<py::dict>(obj)) {
    py::dict d = obj.cast<py::dict>();
    if (!d.contains("descriptors")) {
      throw py::value_error(std::string(which) + ": dict without 'descriptors'");
    }
    return d["descriptors"].cast<py::array>();
  }
  return obj.cast<py::array>();
}

// [N,2] float keypoints (any float dtype) -> CV_32F; `which` names the argument in errors.
cv::Mat ArrayToKeypoints(const py::array& array, const char* which) {
  if (array.ndim() != 2 || array.shape(1) != 2)
    throw py::value_error(std::string(which) + " must be an [N,2] array of (x, y)");
  auto c = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(array);
  return cv::Mat(int(array.shape(0)), 2, CV_32F, const_cast<float*>(c.data())).clone();
}

// A dict as Extractor.extract returns it -> Features.
Features DictToFeatures(const py::dict& d, const char* which) {
  for (const char* key : {"keypoints", "descriptors", "image_size"})
    if (!d.contains(key)) throw py::value_error(std::string(which) + ": dict without '" + key + "'");
  Features f;
  f.keypoints = ArrayToKeypoints(d["keypoints"].cast<py::array>(), which);
  f.descriptors = ArrayToDescriptors(d["descriptors"].cast<py::array>(), which);
  if (f.descriptors.rows != f.keypoints.rows)
    throw py::value_error(std::string(which) + ": " + std::to_string(f.keypoints.rows) +
                          " keypoints but " + std::to_string(f.descriptors.rows) +
                          " descriptors");
  f.scores = cv::Mat::ones(f.keypoints.rows, 1, CV_32F);
  const auto size = d["image_size"].cast<std::pair<int, int>>();
  f.image_size = cv::Size(size.first, size.second);
  return f;
}

// match()'s dict or its matches0 array as Matches (scores 1).
Matches DictOrArrayToMatches(const py::object& matches) {
  py::array m0 = py::isinstance<py::dict>(matches)
                     ? matches.cast<py::dict>()["matches0"].cast<py::array>()
                     : matches.cast<py::array>();
  auto c = py::array_t<int32_t, py::array::c_style | py::array::forcecast>::ensure(m0);
  if (c.ndim() != 1) throw py::value_error("matches0 must be a 1-d array");
  Matches m;
  m.matches0.assign(c.data(), c.data() + c.shape(0));
  m.scores0.assign(m.matches0.size(), 1.0f);
  return m;
}

class PyExtractor {
 public:
  PyExtractor(const std::string& model, int max_keypoints, float score_threshold, int resize,
              const std::string& subpixel, int nms_radius) {
    options_.model = model;
    options_.subpixel = subpixel;
    options_.nms_radius = nms_radius;
    options_.max_keypoints = max_keypoints;
    options_.score_threshold = score_threshold;
    options_.resize = resize;
    options_.Check();
    extractor_ = CreateExtractor(options_);
  }
  py::dict Extract(const py::array& array, const std::string& color) {
    const cv::Mat image = ArrayToImage(array, color);
    Features f;
    {
      py::gil_scoped_release release;
      f = extractor_->Extract(image);
    }
    return FeaturesToDict(f);
  }
  py::array DescribeAt(const py::array& array, const py::array& keypoints,
                       const std::string& color) {
    const cv::Mat image = ArrayToImage(array, color);
    const cv::Mat pts = ArrayToKeypoints(keypoints, "keypoints");
    cv::Mat d;
    {
      py::gil_scoped_release release;
      d = extractor_->DescribeAt(image, pts);
    }
    return MatToArray<float>(d, d.rows, d.cols, false);
  }
  py::array Refine(const py::dict& features0, const py::dict& features1,
                   const py::object& matches, const py::array& image1, float radius,
                   float step, const std::string& color) {
    RefineOptions o;
    o.radius = radius;
    o.step = step;
    o.Check();
    const Features f0 = DictToFeatures(features0, "features0");
    const Features f1 = DictToFeatures(features1, "features1");
    const Matches m = DictOrArrayToMatches(matches);
    const cv::Mat image = ArrayToImage(image1, color);
    cv::Mat out;
    {
      py::gil_scoped_release release;
      out = RefineMatchedKeypoints(*extractor_, image, f0, f1, m, o);
    }
    return MatToArray<float>(out, out.rows, 2, false);
  }
  py::array RefineFlow(const py::dict& features0, const py::dict& features1,
                       const py::object& matches, const py::array& image0,
                       const py::array& image1, int window, int levels, float max_shift,
                       float fb_max, bool normalize, const std::string& color) {
    RefineOptions o;
    o.flow_window = window;
    o.flow_levels = levels;
    o.flow_max_shift = max_shift;
    o.flow_fb_max = fb_max;
    o.flow_normalize = normalize;
    o.Check();
    const Features f0 = DictToFeatures(features0, "features0");
    const Features f1 = DictToFeatures(features1, "features1");
    const Matches m = DictOrArrayToMatches(matches);
    const cv::Mat im0 = ArrayToImage(image0, color), im1 = ArrayToImage(image1, color);
    cv::Mat out;
    {
      py::gil_scoped_release release;
      out = RefineMatchesByFlow(im0, im1, f0, f1, m, o);
    }
    return MatToArray<float>(out, out.rows, 2, false);
  }
  std::string name() const { return extractor_->name(); }
  std::string default_matcher() const { return extractor_->default_matcher(); }
  const ExtractorOptions& options() const { return options_; }

 private:
  ExtractorOptions options_;
  std::unique_ptr<Extractor> extractor_;
};

py::dict Match(const py::object& a, const py::object& b, const std::string& method,
               float temperature, float min_probability, float ratio, bool mutual) {
  MatcherOptions options;
  options.method = method;
  options.temperature = temperature;
  options.min_probability = min_probability;
  options.ratio = ratio;
  options.mutual = mutual;
  options.Check();
  const cv::Mat d0 = ArrayToDescriptors(DescriptorsOf(a, "descriptors0"), "descriptors0");
  const cv::Mat d1 = ArrayToDescriptors(DescriptorsOf(b, "descriptors1"), "descriptors1");
  Matches m;
  {
    py::gil_scoped_release release;
    m = MatchDescriptors(d0, d1, options);
  }
  const int n = int(m.matches0.size());
  py::array_t<int32_t> matches0(n);
  py::array_t<float> scores0(n);
  for (int i = 0; i < n; ++i) {
    matches0.mutable_at(i) = m.matches0[i];
    scores0.mutable_at(i) = m.scores0[i];
  }
  py::dict d;
  d["matches0"] = matches0;
  d["scores0"] = scores0;
  return d;
}

py::array ReadImageArray(const std::string& path) {
  cv::Mat bgr = ReadImage(path), rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  py::array_t<uint8_t> out({rgb.rows, rgb.cols, 3});
  for (int y = 0; y < rgb.rows; ++y) {
    std::memcpy(out.mutable_data(y, 0, 0), rgb.ptr<uint8_t>(y), size_t(rgb.cols) * 3);
  }
  return out;
}

}  // namespace
}  // namespace traqpoint

PYBIND11_MODULE(traqpoint, m) {
  using namespace traqpoint;
  m.doc() = "TraqPoint: learned keypoints trained with track-aware policy gradients";
  m.attr("__version__") = Version();
  py::register_exception<traqpoint::Error>(m, "Error", PyExc_RuntimeError);
  // As the CLI: libtorch's and OpenCV's intra-op threads on every core, and freed tensor
  // memory kept for reuse (util/runtime.h; TRAQPOINT_MALLOC=system before import: off).
  SetNumThreads(0);
  ReuseFreedMemory();

  m.def("set_num_threads", &SetNumThreads, py::arg("n"),
        "Intra-op threads of libtorch and OpenCV (n <= 0: all cores).");
  m.def("num_threads", &NumThreads);
  m.def("shipped_model_path", [] { return ShippedModelPath().string(); },
        "The model file that model='auto' loads ('' when none is installed).");
  m.def("read_image", &ReadImageArray, py::arg("path"),
        "Reads an image file as an HxWx3 uint8 RGB array (errors name the file).");
  m.def("list_features", [](const std::string& path) { return ListFeatureNames(path); },
        py::arg("path"), "Image names in a features.h5 file.");
  m.def("read_features",
        [](const std::string& path, const std::string& name) {
          return FeaturesToDict(ReadFeatures(path, name));
        },
        py::arg("path"), py::arg("name"),
        "One image's features from a features.h5 file, as Extractor.extract returns them.");

  py::class_<PyExtractor>(m, "Extractor")
      .def(py::init<const std::string&, int, float, int, const std::string&, int>(),
           py::arg("model") = "auto", py::arg("max_keypoints") = 4096,
           py::arg("score_threshold") = 0.0f, py::arg("resize") = 0,
           py::arg("subpixel") = "softargmax", py::arg("nms_radius") = 2,
           "model: 'auto' (the shipped model), a model file, a .pth checkpoint, a preset, or "
           "a baseline ('sift', 'rootsift', 'orb', 'akaze'). subpixel: 'softargmax' (the "
           "reference's) or 'parabola' (a parabola per axis on the detector logits). "
           "nms_radius: NMS window radius in px (the reference's 2).")
      .def("extract", &PyExtractor::Extract, py::arg("image"), py::arg("color") = "rgb",
           "image: HxW or HxWx3 (or HxWx4) uint8. Returns a dict: keypoints [N,2] float32 "
           "(x, y pixels), scores [N] float32, descriptors [N,D] (float32, uint8 for ORB), "
           "image_size (w, h).")
      .def("describe_at", &PyExtractor::DescribeAt, py::arg("image"), py::arg("keypoints"),
           py::arg("color") = "rgb",
           "Descriptors [N,D] float32 of the dense map at any keypoints [N,2] (x, y pixels of "
           "image). TraqPoint models only (baselines raise traqpoint.Error).")
      .def("refine", &PyExtractor::Refine, py::arg("features0"), py::arg("features1"),
           py::arg("matches"), py::arg("image1"), py::arg("radius") = 2.0f,
           py::arg("step") = 1.0f, py::arg("color") = "rgb",
           "Match refinement: returns features1's keypoints [N1,2] with each matched one moved "
           "to the point of image1 within `radius` px whose descriptor is most similar to its "
           "match's in features0 (grid of `step` px, then a parabola per axis). matches: "
           "match()'s dict or its matches0 array.")
      .def("refine_flow", &PyExtractor::RefineFlow, py::arg("features0"), py::arg("features1"),
           py::arg("matches"), py::arg("image0"), py::arg("image1"), py::arg("window") = 15,
           py::arg("levels") = 2, py::arg("max_shift") = 4.0f, py::arg("fb_max") = 0.0f,
           py::arg("normalize") = false, py::arg("color") = "rgb",
           "Photometric match refinement (any method): returns features1's keypoints [N1,2] "
           "with each matched one moved to where pyramidal Lucas-Kanade (a `window` px "
           "window, `levels` pyramid levels) tracks its match's point of image0, starting at "
           "the matched keypoint; a keypoint that would move more than `max_shift` px stays, and "
           "(fb_max > 0) one whose round trip back into image0 ends more than fb_max px from "
           "its match; normalize=True runs it on locally normalised images (exposure changes).")
      .def_property_readonly("name", &PyExtractor::name)
      .def_property_readonly("default_matcher", &PyExtractor::default_matcher)
      .def("__repr__", [](const PyExtractor& e) {
        return "traqpoint.Extractor(model='" + e.options().model +
               "', max_keypoints=" + std::to_string(e.options().max_keypoints) + ")";
      });

  m.def("match", &Match, py::arg("features0"), py::arg("features1"),
        py::arg("method") = "dual-softmax", py::arg("temperature") = 20.0f,
        py::arg("min_probability") = traqpoint::kDefaultMinProbability, py::arg("ratio") = 0.8f, py::arg("mutual") = true,
        "Matches two descriptor arrays [N,D] (or the dicts extract returns). method: "
        "'dual-softmax' (TraqPoint's), 'mnn' or 'ratio'. Returns {'matches0': [N0] int32 "
        "(-1 = unmatched), 'scores0': [N0] float32}.");
}
