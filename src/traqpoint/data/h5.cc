// HDF5 2-d dataset reading/writing through the C API, with errors that name the file.
#include "traqpoint/data/h5.h"

#include <hdf5.h>

#include <mutex>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {

// The Debian HDF5 build is not thread-safe: serialise all calls (the loader reads from
// several prefetch threads).
std::mutex& H5Mutex() {
  static std::mutex m;
  return m;
}

void SilenceH5Errors() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

}  // namespace

cv::Mat ReadH5Matrix(const std::filesystem::path& path, const std::string& dataset) {
  CheckFileExists(path, "HDF5 file");
  std::lock_guard<std::mutex> lock(H5Mutex());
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
    std::lock_guard<std::mutex> lock(H5Mutex());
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
