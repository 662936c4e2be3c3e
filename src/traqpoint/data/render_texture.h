// Photographs as renderer textures: finding installed photos with their licences, and
// mip-mapped trilinear sampling so distant or slanted surfaces do not alias.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace traqpoint {

// One photograph and where it came from (for the licence manifest).
struct PhotoInfo {
  std::filesystem::path path;
  std::string package;    // Debian package that installed it ("" for user folders)
  std::string copyright;  // from /usr/share/doc/<package>/copyright, "" if unknown
  std::string license;    // SPDX-like short name, e.g. "CC-BY-SA-4.0"
};

// A Debian package that ships real photographs, and which of its files are photographs.
struct PhotoSource {
  std::string package;
  // Path fragments; a file is used when its path contains one of them (empty = every
  // .jpg/.jpeg/.png the package installs outside /usr/share/doc and /usr/share/icons).
  std::vector<std::string> include;
  // Licence recorded when the package's copyright file has no DEP-5 stanza for the file.
  std::string license_fallback;
};

// The packages surveyed in docs/texture-sources.md, with the photo folders of each (the rest
// of their images are renderings, logos or screenshots). Order = the default package order.
const std::vector<PhotoSource>& KnownPhotoSources();
// Their package names, the default of PhotoLibraryOptions::packages.
std::vector<std::string> KnownPhotoPackages();
// The base pair every install has (scripts/install-deps.sh); scenes made before session 7 used
// only these (`make-scenes --photo-packages lomiri-wallpapers-16.04 mate-backgrounds`).
std::vector<std::string> BasePhotoPackages();

struct PhotoLibraryOptions {
  // Debian packages whose photos are used (files read from /var/lib/dpkg/info/<p>.list,
  // filtered by KnownPhotoSources; a package not in that table gives all its images).
  // Packages that are not installed are skipped.
  std::vector<std::string> packages = KnownPhotoPackages();
  // Path fragments to skip: mate-backgrounds' abstract/desktop folders hold renderings, not
  // photographs.
  std::vector<std::string> exclude = {"/abstract/", "/desktop/"};
  // Extra folders of the user's own photos (*.jpg, *.jpeg, *.png), licence unknown.
  std::vector<std::filesystem::path> extra_dirs;
  bool Check() const;
};

// The photos available on this machine, sorted by path (so a seed picks the same photos
// on every machine with the same packages). Throws a user error naming the packages to
// install when none is found.
std::vector<PhotoInfo> FindPhotos(const PhotoLibraryOptions& options = {});

// Licence of `file` according to a DEP-5 copyright file (the stanza whose Files: pattern
// matches the end of the path; as DEP-5 says, the last matching stanza wins). Fills
// copyright/license; leaves them empty if not found.
void LookUpLicense(const std::filesystem::path& copyright_file, PhotoInfo* photo);

// An image with its mip pyramid (level 0 = the photo, each level half the size), sampled
// with mirrored-repeat wrapping so any surface size can be covered without seams.
class MipTexture {
 public:
  // `image` is CV_8UC3 (BGR). Pyramid levels stop at 4 px.
  explicit MipTexture(const cv::Mat& image);
  int width() const { return levels_[0].cols; }
  int height() const { return levels_[0].rows; }
  int num_levels() const { return static_cast<int>(levels_.size()); }
  const cv::Mat& level(int i) const { return levels_[i]; }

  // Trilinear sample at level-0 texel coordinates (u, v) (pixel centres at integers) with a
  // footprint of `footprint` level-0 texels per screen pixel. Returns BGR in [0, 1].
  Eigen::Vector3f Sample(double u, double v, double footprint) const;
  // Bilinear sample of one level (coordinates in level-0 texels).
  Eigen::Vector3f SampleLevel(int level, double u, double v) const;

 private:
  std::vector<cv::Mat> levels_;
};

// Loads a photo (downscaled so its long side is about `max_side`, decoded at reduced
// resolution by libjpeg when possible) into a MipTexture. Results are cached process-wide
// and shared between threads (textures are read-only after loading).
std::shared_ptr<const MipTexture> LoadPhotoTexture(const std::filesystem::path& path,
                                                   int max_side = 1024);

// Loads a photo as a plain BGR image with its long side at most `max_side` (0 = original).
cv::Mat LoadPhoto(const std::filesystem::path& path, int max_side = 0);

}  // namespace traqpoint
