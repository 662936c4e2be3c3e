// TraqPoint model files: writer, torch-free header reader, tensor reader, by-name loading
// with shape checks, and `--model` spec resolution.
#include "traqpoint/model/model_io.h"

#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>

#include "traqpoint/model/name_map.h"
#include "traqpoint/model/pytorch_checkpoint.h"  // .pth by content (parity engineer)
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

constexpr uint64_t kFixedHeader = 8 + 4 + 4 + 8;  // magic, version, reserved, json length
constexpr uint64_t kAlign = 64;

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  uint8_t b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

std::string ShapeString(const std::vector<int64_t>& s) {
  std::ostringstream os;
  os << "[";
  for (size_t i = 0; i < s.size(); ++i) os << (i ? "," : "") << s[i];
  os << "]";
  return os.str();
}

size_t DtypeSize(const std::string& dtype) {
  if (dtype == "float32") return 4;
  if (dtype == "int64") return 8;
  return 0;
}

std::map<std::string, StateDictReader>& Readers() {
  static std::map<std::string, StateDictReader> readers;
  return readers;
}
std::mutex g_readers_mutex;

const StateDictReader* FindReader(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  std::lock_guard<std::mutex> lock(g_readers_mutex);
  auto it = Readers().find(ext);
  return it == Readers().end() ? nullptr : &it->second;
}

template <typename T>
T ReadLE(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

}  // namespace

bool IsModelFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  if (!in.read(magic, 8)) return false;
  return std::memcmp(magic, kModelFileMagic, 8) == 0;
}

ModelFileHeader ReadModelFileHeader(const fs::path& path) {
  CheckFileExists(path, "model file");
  const std::string where = "model file " + path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) THROW_USER_ERROR("cannot open ", where);
  ModelFileHeader h;
  h.file_size = fs::file_size(path);
  char fixed[kFixedHeader];
  if (h.file_size < kFixedHeader || !in.read(fixed, kFixedHeader))
    THROW_USER_ERROR(where, ": truncated (", h.file_size, " bytes, no complete header)");
  if (std::memcmp(fixed, kModelFileMagic, 8) != 0) {
    // A zip that IsPytorchCheckpoint did not accept: a torch.save file cut short (its
    // central directory is at the end) or damaged. Say so, with the zip reader's reason.
    if (std::memcmp(fixed, "PK\x03\x04", 4) == 0) {
      std::string reason = "no <name>/data.pkl record";
      try {
        ZipReader zip(path);
      } catch (const std::exception& e) {
        reason = e.what();
      }
      THROW_USER_ERROR(where, ": a zip archive that is not a readable PyTorch checkpoint; it "
                       "is truncated or corrupt (", h.file_size, " bytes): ", reason);
    }
    // 0x80 = pickle's PROTO opcode: torch.save before 1.6 wrote a bare pickle stream.
    if (static_cast<unsigned char>(fixed[0]) == 0x80)
      THROW_USER_ERROR(where, ": a legacy (pre-1.6, non-zip) PyTorch checkpoint, which is not "
                       "supported; re-save it with torch.save from torch >= 1.6");
    THROW_USER_ERROR(where, ": not a TraqPoint model file (bad magic)");
  }
  const uint32_t version = ReadLE<uint32_t>(fixed + 8);
  if (version != kModelFileVersion)
    THROW_USER_ERROR(where, ": unsupported format version ", version, " (this build reads ",
                     kModelFileVersion, ")");
  const uint64_t json_len = ReadLE<uint64_t>(fixed + 16);
  if (json_len > h.file_size - kFixedHeader)
    THROW_USER_ERROR(where, ": truncated (header needs ", json_len, " bytes, file has ",
                     h.file_size - kFixedHeader, " after the fixed part)");
  std::string text(json_len, '\0');
  if (!in.read(text.data(), std::streamsize(json_len)))
    THROW_USER_ERROR(where, ": cannot read the JSON header");
  Json j;
  try {
    j = Json::parse(text);
    h.config = j.at("config");
    h.metadata = j.value("metadata", Json::object());
    for (const auto& t : j.at("tensors")) {
      ModelFileTensor mt;
      mt.name = t.at("name").get<std::string>();
      mt.dtype = t.at("dtype").get<std::string>();
      mt.shape = t.at("shape").get<std::vector<int64_t>>();
      mt.offset = t.at("offset").get<uint64_t>();
      mt.nbytes = t.at("nbytes").get<uint64_t>();
      h.tensors.push_back(std::move(mt));
    }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    THROW_USER_ERROR(where, ": corrupt JSON header: ", e.what());
  }
  h.data_offset = (kFixedHeader + json_len + kAlign - 1) / kAlign * kAlign;
  for (const auto& t : h.tensors) {
    const size_t es = DtypeSize(t.dtype);
    if (es == 0) THROW_USER_ERROR(where, ": tensor '", t.name, "' has unknown dtype ", t.dtype);
    uint64_t numel = 1;
    for (int64_t d : t.shape) {
      if (d < 0) THROW_USER_ERROR(where, ": tensor '", t.name, "' has a negative dimension");
      numel *= uint64_t(d);
    }
    if (numel * es != t.nbytes)
      THROW_USER_ERROR(where, ": tensor '", t.name, "' size ", t.nbytes, " does not match ",
                       "shape ", ShapeString(t.shape));
    if (h.data_offset + t.offset + t.nbytes > h.file_size)
      THROW_USER_ERROR(where, ": truncated (tensor '", t.name, "' ends at byte ",
                       h.data_offset + t.offset + t.nbytes, ", file has ", h.file_size, ")");
  }
  return h;
}

void SaveModel(const fs::path& path, TraqPoint& model, const Json& metadata) {
  THROW_CHECK(HostIsLittleEndian(), "model files are little endian");
  const auto named = NamedStateTensors(*model);
  Json tensors = Json::array();
  std::vector<torch::Tensor> data;
  uint64_t offset = 0;
  for (const auto& [name, t] : named) {
    auto c = t.detach().to(torch::kCPU).contiguous();
    std::string dtype;
    if (c.scalar_type() == torch::kInt64) {
      dtype = "int64";
    } else {
      c = c.to(torch::kFloat32).contiguous();
      dtype = "float32";
    }
    const uint64_t nbytes = uint64_t(c.numel()) * c.element_size();
    tensors.push_back({{"name", name},
                       {"dtype", dtype},
                       {"shape", c.sizes().vec()},
                       {"offset", offset},
                       {"nbytes", nbytes}});
    offset += (nbytes + kAlign - 1) / kAlign * kAlign;
    data.push_back(c);
  }
  Json header = {{"format", "traqpoint-model"},
                 {"config", model->config().ToJson()},
                 {"metadata", metadata},
                 {"tensors", tensors}};
  const std::string text = header.dump();
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) THROW_USER_ERROR("cannot open for writing: ", tmp.string());
    const uint32_t version = kModelFileVersion, reserved = 0;
    const uint64_t len = text.size();
    out.write(kModelFileMagic, 8);
    out.write(reinterpret_cast<const char*>(&version), 4);
    out.write(reinterpret_cast<const char*>(&reserved), 4);
    out.write(reinterpret_cast<const char*>(&len), 8);
    out.write(text.data(), std::streamsize(text.size()));
    const uint64_t data_offset = (kFixedHeader + len + kAlign - 1) / kAlign * kAlign;
    const std::string pad(kAlign, '\0');
    out.write(pad.data(), std::streamsize(data_offset - kFixedHeader - len));
    for (const auto& c : data) {
      const uint64_t nbytes = uint64_t(c.numel()) * c.element_size();
      out.write(static_cast<const char*>(c.data_ptr()), std::streamsize(nbytes));
      out.write(pad.data(), std::streamsize((kAlign - nbytes % kAlign) % kAlign));
    }
    out.flush();
    if (!out) THROW_USER_ERROR("write failed: ", tmp.string());
  });
}

std::map<std::string, torch::Tensor> ReadModelTensors(const fs::path& path) {
  THROW_CHECK(HostIsLittleEndian(), "model files are little endian");
  const ModelFileHeader h = ReadModelFileHeader(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) THROW_USER_ERROR("cannot open model file ", path.string());
  std::map<std::string, torch::Tensor> out;
  for (const auto& t : h.tensors) {
    auto tensor = torch::empty(t.shape, t.dtype == "int64" ? torch::kInt64 : torch::kFloat32);
    in.seekg(std::streamoff(h.data_offset + t.offset));
    if (!in.read(static_cast<char*>(tensor.data_ptr()), std::streamsize(t.nbytes)))
      THROW_USER_ERROR("model file ", path.string(), ": cannot read tensor '", t.name, "'");
    if (!out.emplace(t.name, tensor).second)
      THROW_USER_ERROR("model file ", path.string(), ": duplicate tensor '", t.name, "'");
  }
  return out;
}

LoadReport LoadStateDictInto(torch::nn::Module& model,
                             const std::map<std::string, torch::Tensor>& tensors, bool strict,
                             const std::string& source) {
  LoadReport report;
  const auto named = NamedStateTensors(model);
  std::set<std::string> model_keys;
  for (const auto& [name, dst] : named) {
    model_keys.insert(name);
    auto it = tensors.find(name);
    if (it == tensors.end()) {
      report.missing.push_back(name);
      continue;
    }
    if (it->second.sizes() != dst.sizes())
      THROW_USER_ERROR(source, ": tensor '", name, "' has shape ",
                       ShapeString(it->second.sizes().vec()), " but the model expects ",
                       ShapeString(dst.sizes().vec()),
                       " (is the file for another model preset?)");
  }
  for (const auto& kv : tensors)
    if (!model_keys.count(kv.first)) report.unexpected.push_back(kv.first);
  if (strict && (!report.missing.empty() || !report.unexpected.empty())) {
    std::ostringstream os;
    os << source << ": keys do not match the model";
    if (!report.missing.empty())
      os << "; " << report.missing.size() << " missing (first: '" << report.missing[0] << "')";
    if (!report.unexpected.empty())
      os << "; " << report.unexpected.size() << " unexpected (first: '" << report.unexpected[0]
         << "')";
    THROW_USER_ERROR(os.str());
  }
  torch::NoGradGuard no_grad;
  for (const auto& [name, dst] : named) {
    auto it = tensors.find(name);
    if (it == tensors.end()) continue;
    auto dst_t = dst;  // shares storage with the module's tensor
    dst_t.copy_(it->second.to(dst.scalar_type()));
    ++report.loaded;
  }
  return report;
}

void RegisterStateDictReader(const std::string& extension, StateDictReader reader) {
  std::string ext = extension;
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (!ext.empty() && ext[0] != '.') ext = "." + ext;
  std::lock_guard<std::mutex> lock(g_readers_mutex);
  Readers()[ext] = std::move(reader);
}

void LoadWeights(TraqPoint& model, const fs::path& path) {
  CheckFileExists(path, "model file");
  if (IsModelFile(path)) {
    LoadStateDictInto(*model, ReadModelTensors(path), /*strict=*/true,
                      "model file " + path.string());
    return;
  }
  if (IsPytorchCheckpoint(path)) {  // torch.save zip, whatever the extension
    LoadReferenceWeights(model, path);
    return;
  }
  if (const StateDictReader* reader = FindReader(path)) {
    LoadStateDictInto(*model, (*reader)(path), /*strict=*/true, "weights file " + path.string());
    return;
  }
  THROW_USER_ERROR("model file ", path.string(),
                   ": not a TraqPoint model file (bad magic) and no reader for extension '",
                   path.extension().string(), "'");
}

namespace {
std::string JoinInts(const std::vector<int>& v, const char* sep) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + std::to_string(v[i]);
  return s;
}
}  // namespace

TraqPoint DeepenBackbone(TraqPoint& from, const std::vector<int>& depths, uint64_t seed) {
  ModelConfig cfg = from->config();
  const std::vector<int> old = cfg.backbone.depths;
  if (cfg.backbone.type != "convnext")
    THROW_USER_ERROR("--depths: only a ConvNeXt backbone can be deepened (this model's is '",
                     cfg.backbone.type, "')");
  if (depths.size() != old.size())
    THROW_USER_ERROR("--depths: give ", old.size(), " stage depths (the model's are ",
                     JoinInts(old, "/"), "), got ", depths.size());
  bool grows = false;
  for (size_t i = 0; i < old.size(); ++i) {
    if (depths[i] < old[i])
      THROW_USER_ERROR("--depths: stage ", i, " has ", old[i], " blocks; it can only grow, got ",
                       depths[i]);
    grows = grows || depths[i] > old[i];
  }
  if (!grows) THROW_USER_ERROR("--depths ", JoinInts(depths, ","), ": the model already has them");
  cfg.backbone.depths = depths;
  torch::manual_seed(seed);
  TraqPoint grown(cfg);
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& [name, t] : NamedStateTensors(*from)) tensors[name] = t.detach();
  const LoadReport report = LoadStateDictInto(*grown, tensors, /*strict=*/false, "--depths");
  // Only the new blocks' tensors may be missing: "...stages.S.K.*" with K >= the old depth.
  for (const auto& key : report.missing) {
    const auto at = key.find("stages.");
    size_t stage = 0, block = 0;
    bool ok = at != std::string::npos &&
              std::sscanf(key.c_str() + at, "stages.%zu.%zu.", &stage, &block) == 2;
    ok = ok && stage < old.size() && block >= size_t(old[stage]);
    if (!ok) THROW_USER_ERROR("--depths: the grown model's tensor '", key, "' has no source");
  }
  if (!report.unexpected.empty())
    THROW_USER_ERROR("--depths: tensor '", report.unexpected[0], "' has no place in the grown "
                     "model");
  grown->train(from->is_training());
  return grown;
}

TraqPoint LoadModel(const fs::path& path) {
  CheckFileExists(path, "model file");
  if (!IsModelFile(path) && IsPytorchCheckpoint(path)) {  // architecture from the shapes
    TraqPoint model = LoadReferenceCheckpoint(path);
    model->eval();
    return model;
  }
  if (!IsModelFile(path) && FindReader(path)) {
    // A bare reference state_dict carries no config: it is the default architecture.
    TraqPoint model(ModelConfig::Preset("traqpoint-b"));
    LoadWeights(model, path);
    model->eval();
    return model;
  }
  const ModelFileHeader h = ReadModelFileHeader(path);
  ModelConfig cfg;
  try {
    cfg = ModelConfig::FromJson(h.config);
  } catch (const Error& e) {
    THROW_USER_ERROR("model file ", path.string(), ": bad config: ", e.what());
  }
  TraqPoint model(cfg);
  LoadWeights(model, path);
  model->eval();
  return model;
}

// The file this code was loaded from: libtraqpoint.so, a Python module, or the executable
// (a static link).
fs::path ThisModuleFile() {
  Dl_info info{};
  if (::dladdr(reinterpret_cast<void*>(&ThisModuleFile), &info) && info.dli_fname &&
      info.dli_fname[0] != '\0') {
    std::error_code ec;
    const fs::path p = fs::weakly_canonical(info.dli_fname, ec);
    if (!ec) return p;
  }
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof(exe) - 1);
  return n > 0 ? fs::path(std::string(exe, n)) : fs::path();
}

std::vector<fs::path> ShippedModelDirs() {
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("TRAQPOINT_MODEL_DIR")) dirs.emplace_back(env);
  dirs.emplace_back("models");
  const fs::path module = ThisModuleFile();
  if (!module.empty()) {
    const fs::path d = module.parent_path();
    dirs.push_back(d / ".." / "share" / "traqpoint" / "models");  // <prefix>/{bin,lib}
    dirs.push_back(d / ".." / ".." / "share" / "traqpoint" / "models");  // lib/<arch>, python
    dirs.push_back(d / ".." / ".." / "models");  // build/bin/traqpoint in the source tree
  }
#ifdef TRAQPOINT_SOURCE_MODEL_DIR
  dirs.emplace_back(TRAQPOINT_SOURCE_MODEL_DIR);  // build tree: the source checkout's models/
#endif
  return dirs;
}

fs::path FindShippedModel() {
  for (const auto& dir : ShippedModelDirs()) {
    std::error_code ec;
    const fs::path f = dir / "traqpoint-s.tqp";
    if (fs::is_regular_file(f, ec)) return fs::weakly_canonical(f, ec);
  }
  return {};
}

std::string ResolveAutoModel(const std::string& spec) {
  if (spec != "auto") return spec;
  const fs::path f = FindShippedModel();
  if (!f.empty()) return f.string();
  LogWarn("--model auto: no shipped model (models/traqpoint-s.tqp) found; using the "
          "traqpoint-s preset");
  return "traqpoint-s";
}

TraqPoint ResolveModel(const std::string& spec_in) {
  const std::string spec = ResolveAutoModel(spec_in);
  const auto presets = ModelConfig::PresetNames();
  const auto is_preset = [&](const std::string& s) {
    return std::find(presets.begin(), presets.end(), s) != presets.end();
  };
  if (is_preset(spec)) {
    LogWarn("--model " + spec + ": preset with RANDOM weights (untrained); pass a model file " +
            "for meaningful output");
    TraqPoint model(ModelConfig::Preset(spec));
    model->eval();
    return model;
  }
  if (fs::exists(spec) && fs::path(spec).extension() == ".json") {
    // A model config file (docs/model.md): that architecture with random weights.
    ModelConfig cfg;
    try {
      cfg = ModelConfig::FromJson(ReadJsonFile(spec));
    } catch (const std::exception& e) {
      THROW_USER_ERROR("--model ", spec, ": ", e.what());
    }
    LogWarn("--model " + spec + ": config with RANDOM weights (untrained)");
    TraqPoint model(cfg);
    model->eval();
    return model;
  }
  if (fs::exists(spec)) return LoadModel(spec);
  const auto colon = spec.find(':');
  if (colon != std::string::npos && is_preset(spec.substr(0, colon))) {
    TraqPoint model(ModelConfig::Preset(spec.substr(0, colon)));
    LoadWeights(model, spec.substr(colon + 1));
    model->eval();
    return model;
  }
  std::ostringstream known;
  for (size_t i = 0; i < presets.size(); ++i) known << (i ? ", " : "") << presets[i];
  THROW_USER_ERROR("--model '", spec, "': no such file and not a preset (presets: ",
                   known.str(), "; or PRESET:FILE)");
}

torch::Device ParseDevice(const std::string& spec) {
  if (spec == "cpu") return torch::Device(torch::kCPU);
  if (spec != "cuda" && spec.rfind("cuda:", 0) != 0)
    THROW_USER_ERROR("--device must be cpu, cuda or cuda:N, got '", spec, "'");
  int index = 0;
  if (spec.size() > 5) {
    const std::string n = spec.substr(5);
    if (n.empty() || n.find_first_not_of("0123456789") != std::string::npos || n.size() > 3)
      THROW_USER_ERROR("--device ", spec, ": the device index must be a number");
    index = std::stoi(n);
  }
  if (!torch::cuda::is_available())
    THROW_USER_ERROR("--device ", spec, ": this libtorch has no CUDA support (or no GPU is "
                     "visible); Debian's libtorch is CPU-only, use --device cpu");
  const int count = int(torch::cuda::device_count());
  if (index >= count)
    THROW_USER_ERROR("--device ", spec, ": only ", count, " CUDA device(s) are visible");
  return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(index));
}

}  // namespace traqpoint
