// hloc-layout HDF5 reading and writing with the HDF5 C API.
#include "traqpoint/features/h5io.h"

#include <hdf5.h>

#include <algorithm>
#include <cstring>

#include "traqpoint/data/h5.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

// HDF5 prints its own error stack by default; we report errors ourselves with file names.
void SilenceHdf5() {
  static const bool done = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

// Closes an HDF5 handle of any kind when it goes out of scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

hid_t CreateFile(const fs::path& path) {
  SilenceHdf5();
  if (path.has_parent_path() && !path.parent_path().empty())
    fs::create_directories(path.parent_path());
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (f < 0) THROW_USER_ERROR("cannot create HDF5 file: ", path.string());
  return f;
}

hid_t OpenFile(const fs::path& path) {
  SilenceHdf5();
  CheckFileExists(path, "HDF5 file");
  ProbeHdf5File(path);  // libhdf5 itself can crash on corrupt files (data/h5.h)
  if (H5Fis_hdf5(path.c_str()) <= 0) THROW_USER_ERROR("not an HDF5 file: ", path.string());
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) THROW_USER_ERROR("cannot open HDF5 file: ", path.string());
  return f;
}

// Creates group `name`, with intermediate groups for every '/' in it.
hid_t CreateGroup(hid_t file, const std::string& name, const fs::path& path) {
  if (name.empty() || name.front() == '/' || name.back() == '/' ||
      name.find("//") != std::string::npos)
    THROW_USER_ERROR("invalid name '", name, "' for HDF5 file ", path.string());
  if (H5Lexists(file, name.c_str(), H5P_DEFAULT) > 0)
    THROW_USER_ERROR("duplicate entry '", name, "' in ", path.string());
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  const hid_t g = H5Gcreate2(file, name.c_str(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT);
  if (g < 0) THROW_USER_ERROR("cannot create group '", name, "' in ", path.string());
  return g;
}

void WriteDataset(hid_t group, const char* name, hid_t file_type, hid_t mem_type,
                  const std::vector<hsize_t>& dims, const void* data, const fs::path& path) {
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle ds(H5Dcreate2(group, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT,
                       H5P_DEFAULT),
            H5Dclose);
  if (!ds.ok()) THROW_USER_ERROR("cannot create dataset '", name, "' in ", path.string());
  hsize_t total = 1;
  for (hsize_t d : dims) total *= d;
  if (total > 0 && H5Dwrite(ds.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    THROW_USER_ERROR("cannot write dataset '", name, "' in ", path.string());
}

struct Dataset {
  std::vector<hsize_t> dims;
  bool integer_u8 = false;  // on-disk type is a 1-byte integer
};

Dataset InspectDataset(hid_t group, const std::string& where, const char* name) {
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0)
    THROW_USER_ERROR("missing dataset '", name, "' in ", where);
  Handle ds(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) THROW_USER_ERROR("cannot open dataset '", name, "' in ", where);
  Handle space(H5Dget_space(ds.get()), H5Sclose);
  Dataset out;
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) THROW_USER_ERROR("bad dataspace of '", name, "' in ", where);
  out.dims.resize(rank);
  H5Sget_simple_extent_dims(space.get(), out.dims.data(), nullptr);
  Handle type(H5Dget_type(ds.get()), H5Tclose);
  out.integer_u8 = H5Tget_class(type.get()) == H5T_INTEGER && H5Tget_size(type.get()) == 1;
  // The dimensions come from the file: bound them before anything is allocated for them. A
  // dataset of fill values can declare far more elements than the file holds; our writers
  // store data uncompressed, so allow 16 x the file size (compressed files from elsewhere).
  hsize_t file_size = 0;
  const hid_t file = H5Iget_file_id(group);
  if (file >= 0) {
    H5Fget_filesize(file, &file_size);
    H5Fclose(file);
  }
  long double elements = 1;
  for (hsize_t d : out.dims) elements *= static_cast<long double>(d);
  const long double limit = 16.0L * file_size + (1 << 20);
  if (elements * 8 > limit)
    THROW_USER_ERROR("dataset '", name, "' in ", where, " declares ", double(elements),
                     " elements, more than a file of ", file_size, " bytes can hold");
  return out;
}

// Reads a whole dataset converted to `mem_type` into `data` (sized by the caller).
void ReadDataset(hid_t group, const std::string& where, const char* name, hid_t mem_type,
                 void* data, size_t count) {
  if (count == 0) return;
  Handle ds(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (!ds.ok() || H5Dread(ds.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    THROW_USER_ERROR("cannot read dataset '", name, "' in ", where);
}

hid_t OpenGroup(hid_t file, const std::string& name, const fs::path& path,
                const std::string& what) {
  // H5Lexists fails on a missing intermediate group, so check each prefix.
  size_t pos = 0;
  while (true) {
    pos = name.find('/', pos + 1);
    const std::string prefix = name.substr(0, pos);
    if (prefix.empty() || H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0)
      THROW_USER_ERROR(what, " '", name, "' not found in ", path.string());
    if (pos == std::string::npos) break;
  }
  const hid_t g = H5Gopen2(file, name.c_str(), H5P_DEFAULT);
  if (g < 0) THROW_USER_ERROR("cannot open ", what, " '", name, "' in ", path.string());
  return g;
}

}  // namespace

FeatureFileWriter::FeatureFileWriter(const fs::path& path) : path_(path) {
  file_ = CreateFile(path);
}

FeatureFileWriter::~FeatureFileWriter() {
  if (file_ >= 0) H5Fclose(file_);
}

void FeatureFileWriter::Close() {
  THROW_CHECK_GE(file_, 0, "file already closed");
  const herr_t st = H5Fclose(file_);
  file_ = -1;
  if (st < 0) THROW_USER_ERROR("cannot close HDF5 file: ", path_.string());
}

void FeatureFileWriter::Write(const std::string& name, const Features& f) {
  THROW_CHECK_GE(file_, 0, "file already closed");
  const int n = f.size();
  THROW_CHECK(n == 0 || (f.keypoints.cols == 2 && f.keypoints.type() == CV_32F), "keypoints");
  THROW_CHECK(f.scores.empty() || int(f.scores.total()) == n, "scores size");
  THROW_CHECK(f.descriptors.empty() || f.descriptors.rows == n, "descriptor rows");
  Handle g(CreateGroup(file_, name, path_), H5Gclose);
  const cv::Mat kp = n ? f.keypoints.clone() : cv::Mat(0, 2, CV_32F);
  WriteDataset(g.get(), "keypoints", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
               {hsize_t(n), 2}, kp.ptr(), path_);
  // hloc stores descriptors transposed, [D,N].
  const int d = f.descriptors.cols;
  const bool binary = f.descriptors.type() == CV_8U;
  cv::Mat dt;
  if (n > 0 && d > 0) cv::transpose(f.descriptors, dt);
  WriteDataset(g.get(), "descriptors", binary ? H5T_STD_U8LE : H5T_IEEE_F32LE,
               binary ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT, {hsize_t(d), hsize_t(n)},
               dt.empty() ? nullptr : dt.ptr(), path_);
  std::vector<float> scores(n, 1.0f);
  for (int i = 0; i < n && !f.scores.empty(); ++i) scores[i] = f.scores.at<float>(i);
  WriteDataset(g.get(), "scores", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {hsize_t(n)},
               scores.data(), path_);
  const int64_t size[2] = {f.image_size.width, f.image_size.height};
  WriteDataset(g.get(), "image_size", H5T_STD_I64LE, H5T_NATIVE_INT64, {2}, size, path_);
}

MatchFileWriter::MatchFileWriter(const fs::path& path) : path_(path) {
  file_ = CreateFile(path);
}

MatchFileWriter::~MatchFileWriter() {
  if (file_ >= 0) H5Fclose(file_);
}

void MatchFileWriter::Close() {
  THROW_CHECK_GE(file_, 0, "file already closed");
  const herr_t st = H5Fclose(file_);
  file_ = -1;
  if (st < 0) THROW_USER_ERROR("cannot close HDF5 file: ", path_.string());
}

void MatchFileWriter::Write(const std::string& name0, const std::string& name1,
                            const Matches& m) {
  THROW_CHECK_GE(file_, 0, "file already closed");
  THROW_CHECK_EQ(m.matches0.size(), m.scores0.size());
  Handle g(CreateGroup(file_, PairKey(name0, name1), path_), H5Gclose);
  std::vector<int32_t> idx(m.matches0.begin(), m.matches0.end());
  const hsize_t n = idx.size();
  WriteDataset(g.get(), "matches0", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, idx.data(), path_);
  WriteDataset(g.get(), "matching_scores0", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n},
               m.scores0.data(), path_);
}

std::string PairKey(const std::string& name0, const std::string& name1) {
  std::string a = name0, b = name1;
  std::replace(a.begin(), a.end(), '/', '-');
  std::replace(b.begin(), b.end(), '/', '-');
  return a + "/" + b;
}

namespace {

herr_t CollectFeatureGroups(hid_t group, const char* name, const H5L_info_t* info,
                            void* op_data) {
  auto* names = static_cast<std::vector<std::string>*>(op_data);
  const std::string n = name;
  const std::string suffix = "keypoints";
  if (n == suffix) {
    names->push_back("");  // keypoints at the root: an unnamed group, ignored below
  } else if (n.size() > suffix.size() + 1 &&
             n.compare(n.size() - suffix.size() - 1, std::string::npos, "/" + suffix) == 0) {
    names->push_back(n.substr(0, n.size() - suffix.size() - 1));
  }
  return 0;
}

}  // namespace

std::vector<std::string> ListFeatureNames(const fs::path& path) {
  Handle f(OpenFile(path), H5Fclose);
  std::vector<std::string> names;
  if (H5Lvisit(f.get(), H5_INDEX_NAME, H5_ITER_INC, CollectFeatureGroups, &names) < 0)
    THROW_USER_ERROR("cannot list the contents of ", path.string());
  names.erase(std::remove(names.begin(), names.end(), std::string()), names.end());
  std::sort(names.begin(), names.end());
  return names;
}

Features ReadFeatures(const fs::path& path, const std::string& name) {
  Handle f(OpenFile(path), H5Fclose);
  Handle g(OpenGroup(f.get(), name, path, "image"), H5Gclose);
  const std::string where = "'" + name + "' of " + path.string();
  Features out;
  const Dataset kd = InspectDataset(g.get(), where, "keypoints");
  if (kd.dims.size() != 2 || kd.dims[1] != 2)
    THROW_USER_ERROR("keypoints must be [N,2] in ", where);
  const int n = int(kd.dims[0]);
  out.keypoints.create(n, 2, CV_32F);
  ReadDataset(g.get(), where, "keypoints", H5T_NATIVE_FLOAT, out.keypoints.ptr(), 2 * n);

  out.scores = cv::Mat(n, 1, CV_32F, cv::Scalar(1.0f));
  if (H5Lexists(g.get(), "scores", H5P_DEFAULT) > 0) {
    const Dataset sd = InspectDataset(g.get(), where, "scores");
    hsize_t total = 1;
    for (hsize_t d : sd.dims) total *= d;
    if (total != hsize_t(n)) THROW_USER_ERROR("scores must have N=", n, " values in ", where);
    ReadDataset(g.get(), where, "scores", H5T_NATIVE_FLOAT, out.scores.ptr(), n);
  }

  if (H5Lexists(g.get(), "descriptors", H5P_DEFAULT) > 0) {
    const Dataset dd = InspectDataset(g.get(), where, "descriptors");
    if (dd.dims.size() != 2 || dd.dims[1] != hsize_t(n))
      THROW_USER_ERROR("descriptors must be [D,N] with N=", n, " in ", where);
    const int d = int(dd.dims[0]);
    cv::Mat dt(d, n, dd.integer_u8 ? CV_8U : CV_32F);
    ReadDataset(g.get(), where, "descriptors",
                dd.integer_u8 ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT, dt.ptr(), size_t(d) * n);
    if (n > 0 && d > 0) {
      cv::transpose(dt, out.descriptors);
    } else {
      out.descriptors.create(n, d, dt.type());
    }
  } else {
    out.descriptors.create(n, 0, CV_32F);
  }

  if (H5Lexists(g.get(), "image_size", H5P_DEFAULT) > 0) {
    const Dataset id = InspectDataset(g.get(), where, "image_size");
    if (id.dims.size() != 1 || id.dims[0] != 2)
      THROW_USER_ERROR("image_size must have 2 values in ", where);
    int64_t size[2];
    ReadDataset(g.get(), where, "image_size", H5T_NATIVE_INT64, size, 2);
    out.image_size = cv::Size(int(size[0]), int(size[1]));
  }
  return out;
}

Matches ReadMatches(const fs::path& path, const std::string& name0, const std::string& name1) {
  Handle f(OpenFile(path), H5Fclose);
  const std::string key = PairKey(name0, name1);
  Handle g(OpenGroup(f.get(), key, path, "pair"), H5Gclose);
  const std::string where = "pair '" + key + "' of " + path.string();
  const Dataset md = InspectDataset(g.get(), where, "matches0");
  if (md.dims.size() != 1) THROW_USER_ERROR("matches0 must be [N0] in ", where);
  const size_t n = md.dims[0];
  Matches out;
  out.matches0.resize(n);
  ReadDataset(g.get(), where, "matches0", H5T_NATIVE_INT, out.matches0.data(), n);
  out.scores0.assign(n, 0.0f);
  if (H5Lexists(g.get(), "matching_scores0", H5P_DEFAULT) > 0) {
    const Dataset sd = InspectDataset(g.get(), where, "matching_scores0");
    if (sd.dims.size() != 1 || sd.dims[0] != n)
      THROW_USER_ERROR("matching_scores0 must be [N0] in ", where);
    ReadDataset(g.get(), where, "matching_scores0", H5T_NATIVE_FLOAT, out.scores0.data(), n);
  }
  return out;
}

void WriteFeaturesFile(const fs::path& path,
                       const std::vector<std::pair<std::string, Features>>& features) {
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    FeatureFileWriter w(tmp);
    for (const auto& [name, f] : features) w.Write(name, f);
    w.Close();
  });
}

namespace {

void WriteStringAttribute(hid_t obj, const char* name, const std::string& value) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), std::max<size_t>(1, value.size()));
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
              H5Aclose);
  const std::string padded = value.empty() ? std::string(1, '\0') : value;
  if (!attr.ok() || H5Awrite(attr.get(), type.get(), padded.data()) < 0)
    THROW_USER_ERROR("cannot write attribute '", name, "'");
}

void WriteScalarAttribute(hid_t obj, const char* name, hid_t type, const void* value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj, name, type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.ok() || H5Awrite(attr.get(), type, value) < 0)
    THROW_USER_ERROR("cannot write attribute '", name, "'");
}

bool ReadStringAttribute(hid_t obj, const char* name, std::string* value) {
  if (H5Aexists(obj, name) <= 0) return false;
  Handle attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) > 0) return false;
  const size_t n = H5Tget_size(type.get());
  if (n > (1u << 20)) return false;
  std::string buf(n, '\0');
  if (H5Aread(attr.get(), type.get(), buf.data()) < 0) return false;
  buf.resize(std::strlen(buf.c_str()));
  *value = buf;
  return true;
}

}  // namespace

void WriteTracksFile(const fs::path& path, const TrackSet& t) {
  const int64_t n_tracks = t.num_tracks();
  const int64_t n_obs = int64_t(t.frames.size());
  THROW_CHECK(n_tracks >= 0 && t.offsets.front() == 0 && t.offsets.back() == n_obs,
              "track offsets do not cover the observations");
  THROW_CHECK(t.keypoints.rows == n_obs && (n_obs == 0 || t.keypoints.cols == 2),
              "track keypoints must be [M,2]");
  THROW_CHECK(t.descriptors.rows == n_tracks, "track descriptors must have one row per track");
  const bool binary = t.descriptors.type() == CV_8U;
  THROW_CHECK(binary || t.descriptors.empty() || t.descriptors.type() == CV_32F,
              "track descriptors must be float32 or uint8");
  Handle f(CreateFile(path), H5Fclose);
  // Frame names: fixed-length strings (the longest name), readable by h5py as bytes.
  size_t longest = 1;
  for (const auto& n : t.frame_names) longest = std::max(longest, n.size());
  std::string names(longest * t.frame_names.size(), '\0');
  for (size_t i = 0; i < t.frame_names.size(); ++i)
    std::memcpy(&names[i * longest], t.frame_names[i].data(), t.frame_names[i].size());
  Handle str(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(str.get(), longest);
  WriteDataset(f.get(), "frame_names", str.get(), str.get(), {hsize_t(t.frame_names.size())},
               names.data(), path);
  WriteDataset(f.get(), "track_offsets", H5T_STD_I64LE, H5T_NATIVE_INT64,
               {hsize_t(t.offsets.size())}, t.offsets.data(), path);
  WriteDataset(f.get(), "track_frames", H5T_STD_I32LE, H5T_NATIVE_INT32, {hsize_t(n_obs)},
               t.frames.data(), path);
  const cv::Mat kp = n_obs ? cv::Mat(t.keypoints.clone()) : cv::Mat(0, 2, CV_32F);
  WriteDataset(f.get(), "track_keypoints", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
               {hsize_t(n_obs), 2}, kp.ptr(), path);
  const cv::Mat desc = t.descriptors.clone();
  WriteDataset(f.get(), "track_descriptors", binary ? H5T_STD_U8LE : H5T_IEEE_F32LE,
               binary ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT,
               {hsize_t(n_tracks), hsize_t(desc.cols)}, desc.ptr(), path);
  std::vector<int32_t> lengths(n_tracks);
  for (int64_t i = 0; i < n_tracks; ++i) lengths[i] = int32_t(t.offsets[i + 1] - t.offsets[i]);
  WriteDataset(f.get(), "track_lengths", H5T_STD_I32LE, H5T_NATIVE_INT32, {hsize_t(n_tracks)},
               lengths.data(), path);
  WriteStringAttribute(f.get(), "method", t.method);
  WriteScalarAttribute(f.get(), "aktl", H5T_NATIVE_DOUBLE, &t.aktl);
  const int64_t nf = int64_t(t.frame_names.size());
  WriteScalarAttribute(f.get(), "num_frames", H5T_NATIVE_INT64, &nf);
  if (H5Fflush(f.get(), H5F_SCOPE_GLOBAL) < 0) THROW_USER_ERROR("cannot write ", path.string());
}

TrackSet ReadTracksFile(const fs::path& path) {
  Handle f(OpenFile(path), H5Fclose);
  const std::string where = path.string();
  TrackSet t;
  const Dataset nd = InspectDataset(f.get(), where, "frame_names");
  {
    Handle ds(H5Dopen2(f.get(), "frame_names", H5P_DEFAULT), H5Dclose);
    Handle type(H5Dget_type(ds.get()), H5Tclose);
    if (nd.dims.size() != 1 || H5Tget_class(type.get()) != H5T_STRING ||
        H5Tis_variable_str(type.get()) > 0)
      THROW_USER_ERROR("frame_names must be fixed-length strings [F] in ", where);
    const size_t len = H5Tget_size(type.get());
    const size_t count = nd.dims[0];
    if (len == 0 || len > 4096 || count > (size_t(1) << 24))
      THROW_USER_ERROR("frame_names has an implausible size in ", where);
    std::string buf(len * count, '\0');
    if (count && H5Dread(ds.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) < 0)
      THROW_USER_ERROR("cannot read dataset 'frame_names' in ", where);
    for (size_t i = 0; i < count; ++i) {
      const std::string s = buf.substr(i * len, len);
      t.frame_names.push_back(s.substr(0, s.find('\0')));
    }
  }
  const Dataset od = InspectDataset(f.get(), where, "track_offsets");
  if (od.dims.size() != 1 || od.dims[0] < 1)
    THROW_USER_ERROR("track_offsets must be [T+1] in ", where);
  t.offsets.resize(od.dims[0]);
  ReadDataset(f.get(), where, "track_offsets", H5T_NATIVE_INT64, t.offsets.data(),
              t.offsets.size());
  const Dataset fd = InspectDataset(f.get(), where, "track_frames");
  if (fd.dims.size() != 1) THROW_USER_ERROR("track_frames must be [M] in ", where);
  const size_t m = fd.dims[0];
  for (size_t i = 0; i < t.offsets.size(); ++i) {
    if (t.offsets[i] < 0 || uint64_t(t.offsets[i]) > m || (i && t.offsets[i] < t.offsets[i - 1]) ||
        (i == 0 && t.offsets[0] != 0) || (i + 1 == t.offsets.size() && uint64_t(t.offsets[i]) != m))
      THROW_USER_ERROR("track_offsets are not increasing from 0 to M=", m, " in ", where);
  }
  t.frames.resize(m);
  ReadDataset(f.get(), where, "track_frames", H5T_NATIVE_INT32, t.frames.data(), m);
  const Dataset kd = InspectDataset(f.get(), where, "track_keypoints");
  if (kd.dims.size() != 2 || kd.dims[0] != m || kd.dims[1] != 2)
    THROW_USER_ERROR("track_keypoints must be [M,2] with M=", m, " in ", where);
  t.keypoints.create(int(m), 2, CV_32F);
  ReadDataset(f.get(), where, "track_keypoints", H5T_NATIVE_FLOAT, t.keypoints.ptr(), 2 * m);
  const Dataset dd = InspectDataset(f.get(), where, "track_descriptors");
  const size_t n_tracks = t.offsets.size() - 1;
  if (dd.dims.size() != 2 || dd.dims[0] != n_tracks || dd.dims[1] > 65536)
    THROW_USER_ERROR("track_descriptors must be [T,D] with T=", n_tracks, " in ", where);
  t.descriptors.create(int(n_tracks), int(dd.dims[1]), dd.integer_u8 ? CV_8U : CV_32F);
  ReadDataset(f.get(), where, "track_descriptors",
              dd.integer_u8 ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT, t.descriptors.ptr(),
              n_tracks * dd.dims[1]);
  ReadStringAttribute(f.get(), "method", &t.method);
  if (H5Aexists(f.get(), "aktl") > 0) {
    Handle attr(H5Aopen(f.get(), "aktl", H5P_DEFAULT), H5Aclose);
    H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &t.aktl);
  }
  return t;
}

}  // namespace traqpoint
