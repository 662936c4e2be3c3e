// HDF5 2-d dataset reading/writing through the C API, with errors that name the file.
#include "traqpoint/data/h5.h"

#include <hdf5.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {

void SilenceH5Errors() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

// The probe's child: open the file and walk it the way the readers do, every error ignored
// so that the walk goes on: in each group a by-name lookup (H5Lexists, which runs the symbol
// table and local heap code where the known crash is), its links by name, and each object
// opened (datasets: dataspace, type, creation properties). Exit 0 when the walk ends, 3 when
// the file cannot be opened at all (a clean error the real reader reports).
struct ProbeWalk {
  int objects = 0;
  static constexpr int kMaxObjects = 200000, kMaxDepth = 64;
};

herr_t CollectLinkName(hid_t, const char* name, const H5L_info_t*, void* out) {
  static_cast<std::vector<std::string>*>(out)->emplace_back(name);
  return static_cast<std::vector<std::string>*>(out)->size() < 100000 ? 0 : 1;
}

void ProbeGroup(hid_t group, int depth, ProbeWalk* walk) {
  H5Lexists(group, "traqpoint-probe-absent-name", H5P_DEFAULT);
  std::vector<std::string> names;
  hsize_t idx = 0;
  H5Literate(group, H5_INDEX_NAME, H5_ITER_INC, &idx, CollectLinkName, &names);
  for (const auto& name : names) {
    if (++walk->objects > ProbeWalk::kMaxObjects) return;
    if (H5Lexists(group, name.c_str(), H5P_DEFAULT) <= 0) continue;
    const hid_t obj = H5Oopen(group, name.c_str(), H5P_DEFAULT);
    if (obj < 0) continue;
    const H5I_type_t type = H5Iget_type(obj);
    if (type == H5I_GROUP && depth < ProbeWalk::kMaxDepth) {
      ProbeGroup(obj, depth + 1, walk);
    } else if (type == H5I_DATASET) {
      const hid_t space = H5Dget_space(obj);
      if (space >= 0) {
        H5Sget_simple_extent_ndims(space);
        H5Sclose(space);
      }
      const hid_t dtype = H5Dget_type(obj);
      if (dtype >= 0) H5Tclose(dtype);
      const hid_t dcpl = H5Dget_create_plist(obj);
      if (dcpl >= 0) H5Pclose(dcpl);
    }
    H5Oclose(obj);
  }
}

[[noreturn]] void ProbeChild(const char* path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (H5Fis_hdf5(path) <= 0) ::_exit(3);
  const hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) ::_exit(3);
  ProbeWalk walk;
  ProbeGroup(f, 0, &walk);
  H5Fclose(f);
  ::_exit(0);
}

}  // namespace

std::mutex& Hdf5Mutex() {
  static std::mutex m;
  return m;
}

void ProbeHdf5File(const std::filesystem::path& path) {
  const char* env = std::getenv("TRAQPOINT_HDF5_PROBE");
  if (env && std::string(env) == "0") return;
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return;  // the reader reports a missing file
  const auto mtime = std::filesystem::last_write_time(path, ec).time_since_epoch().count();
  const std::string key = std::filesystem::absolute(path, ec).string() + "|" +
                          std::to_string(size) + "|" + std::to_string(mtime);
  static std::mutex seen_mutex;
  static std::set<std::string> seen;
  {
    std::lock_guard<std::mutex> lock(seen_mutex);
    if (seen.count(key)) return;
  }
  const std::string p = path.string();
  pid_t child;
  {
    std::lock_guard<std::mutex> lock(Hdf5Mutex());
    std::fflush(nullptr);
    child = ::fork();
    if (child == 0) ProbeChild(p.c_str());
  }
  if (child < 0) return;  // no process to spare: read without the probe
  int status = 0;
  // A probe that hangs (libhdf5 looping on corrupt metadata) is killed after 60 s.
  for (int waited_ms = 0;; waited_ms += 5) {
    const pid_t r = ::waitpid(child, &status, WNOHANG);
    if (r == child) break;
    if (r < 0) return;
    if (waited_ms >= 60000) {
      ::kill(child, SIGKILL);
      ::waitpid(child, &status, 0);
      THROW_USER_ERROR(p, ": corrupt HDF5 file (libhdf5 did not finish reading its metadata "
                          "within 60 s)");
    }
    ::usleep(5000);
  }
  const bool clean = WIFEXITED(status) && (WEXITSTATUS(status) == 0 || WEXITSTATUS(status) == 3);
  if (!clean) {
    const std::string how = WIFSIGNALED(status)
                                ? std::string("signal ") + std::to_string(WTERMSIG(status)) +
                                      " (" + strsignal(WTERMSIG(status)) + ")"
                                : "exit status " + std::to_string(WEXITSTATUS(status));
    THROW_USER_ERROR(p, ": corrupt HDF5 file: libhdf5 crashed reading its metadata in a probe "
                        "process (", how, "); the file is refused");
  }
  std::lock_guard<std::mutex> lock(seen_mutex);
  seen.insert(key);
}

cv::Mat ReadH5Matrix(const std::filesystem::path& path, const std::string& dataset) {
  CheckFileExists(path, "HDF5 file");
  ProbeHdf5File(path);
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  SilenceH5Errors();
  if (H5Fis_hdf5(path.c_str()) <= 0)
    THROW_USER_ERROR(path.string(), ": not an HDF5 file (truncated or corrupt)");
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) THROW_USER_ERROR(path.string(), ": cannot open HDF5 file");
  const hid_t ds = H5Dopen2(file, dataset.c_str(), H5P_DEFAULT);
  if (ds < 0) {
    H5Fclose(file);
    THROW_USER_ERROR(path.string(), ": no dataset '", dataset, "'");
  }
  const hid_t space = H5Dget_space(ds);
  const int ndims = H5Sget_simple_extent_ndims(space);
  hsize_t dims[3] = {0, 0, 0};
  if (ndims >= 2 && ndims <= 3) H5Sget_simple_extent_dims(space, dims, nullptr);
  H5Sclose(space);
  if (ndims < 2 || ndims > 3 || (ndims == 3 && dims[2] != 1)) {
    H5Dclose(ds);
    H5Fclose(file);
    THROW_USER_ERROR(path.string(), ": dataset '", dataset, "' is not 2-d (", ndims, " dims)");
  }
  cv::Mat m(static_cast<int>(dims[0]), static_cast<int>(dims[1]), CV_32F);
  const herr_t st = H5Dread(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data);
  H5Dclose(ds);
  H5Fclose(file);
  if (st < 0) THROW_USER_ERROR(path.string(), ": cannot read dataset '", dataset, "' (corrupt?)");
  return m;
}

void WriteH5Matrix(const std::filesystem::path& path, const cv::Mat& m_in,
                   const std::string& dataset) {
  THROW_CHECK(m_in.type() == CV_32F, "WriteH5Matrix wants CV_32F");
  const cv::Mat m = m_in.isContinuous() ? m_in : m_in.clone();
  WriteFileAtomically(path, [&](const std::filesystem::path& tmp) {
    std::lock_guard<std::mutex> lock(Hdf5Mutex());
    SilenceH5Errors();
    const hid_t file = H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    if (file < 0) THROW_USER_ERROR("cannot create HDF5 file ", tmp.string());
    const hsize_t dims[2] = {static_cast<hsize_t>(m.rows), static_cast<hsize_t>(m.cols)};
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t ds = H5Dcreate2(file, dataset.c_str(), H5T_IEEE_F32LE, space, H5P_DEFAULT,
                                H5P_DEFAULT, H5P_DEFAULT);
    herr_t st = ds >= 0 ? H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data)
                        : -1;
    if (ds >= 0) H5Dclose(ds);
    H5Sclose(space);
    H5Fclose(file);
    if (st < 0) THROW_USER_ERROR("cannot write dataset ", dataset, " to ", path.string());
  });
}

}  // namespace traqpoint
