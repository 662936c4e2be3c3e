// The project's one pickle interpreter (protocols 2-5), without Python and without torch.
// Two readers use it: PyTorch checkpoints (model/pytorch_checkpoint.cc: zip + pickle + storages)
// and NumPy object arrays such as the MegaDepth scene_info files (data/pickle.cc). A pickle is
// a program, and a checkpoint from a stranger is the classic attack vector, so:
//   - every Python global a pickle may name is in one allow-list (PickleAllowList, pickle.cc),
//     in one profile per reader; any other global is refused when the pickle names it;
//   - nothing is ever called: a REDUCE, NEWOBJ, BUILD or persistent id of an allowed global is
//     handed to the reader's hooks, which build plain data (an array, a tensor view) or refuse;
//   - memo indices, lengths and nesting are bounded by the input; containers cannot contain
//     themselves (a cycle is an error), and values are freed without recursion.
// Opcodes as documented in Python's Lib/pickletools.py.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

namespace traqpoint {

struct PickleValue;
using PickleRef = std::shared_ptr<PickleValue>;

// What a reader's hook builds from an allowed global (an ndarray, a storage, a tensor).
class PickleNative {
 public:
  virtual ~PickleNative() = default;
  virtual std::string TypeName() const = 0;
  // Pickle values it holds (an object ndarray's elements): walked by the cycle check and
  // released by the iterative teardown. nullptr when it holds none.
  virtual std::vector<PickleRef>* Children() { return nullptr; }
};

struct PickleValue {
  enum class Kind { kNone, kBool, kInt, kFloat, kStr, kBytes, kList, kTuple, kDict, kGlobal,
                    kObject, kNative };
  Kind kind = Kind::kNone;
  bool b = false;
  int64_t i = 0;
  double f = 0;
  std::string s;                 // str (UTF-8), bytes, "module.name" of a global, object class
  std::vector<PickleRef> items;  // list / tuple; dict as k0, v0, k1, v1, ... in insertion
                                 // order; object: its constructor arguments
  PickleRef state;               // object: its BUILD state
  std::shared_ptr<PickleNative> native;  // kNative
  // dict: str/int key -> index of the key in `items` (a repeated key replaces the value).
  std::unordered_map<std::string, size_t> dict_index;

  PickleValue() = default;
  explicit PickleValue(Kind k) : kind(k) {}
  PickleValue(const PickleValue&) = delete;
  PickleValue& operator=(const PickleValue&) = delete;
  ~PickleValue();  // iterative: deeply nested values must not overflow the stack when freed

  bool is_none() const { return kind == Kind::kNone; }
  bool is_int() const { return kind == Kind::kInt || kind == Kind::kBool; }
  size_t dict_size() const { return items.size() / 2; }
  template <typename T>
  T* As() const { return kind == Kind::kNative ? dynamic_cast<T*>(native.get()) : nullptr; }
  std::string TypeName() const;  // "str", "tuple of 3", "global torch.FloatStorage", ...
};

PickleRef MakePickleValue(PickleValue::Kind kind);

// Which reader a pickle is read for: each profile has its own list of allowed globals.
enum class PickleProfile {
  kNumpyObjects,     // numpy.save object arrays: ndarray reconstruction, dtypes, scalars
  kTorchCheckpoint,  // torch.save state dicts: tensors, parameters, storages, OrderedDict
};

// The allowed globals of a profile, as "module.name".
const std::vector<std::string>& PickleAllowList(PickleProfile profile);
bool IsAllowedPickleGlobal(PickleProfile profile, const std::string& global);

// How a reader builds its objects. The interpreter checks the shapes it can (a REDUCE's
// callable is an allowed global, its arguments a tuple) and leaves the rest to the hooks, which
// throw (PickleFail) for anything they do not expect.
struct PickleHooks {
  PickleProfile profile = PickleProfile::kNumpyObjects;
  // REDUCE `global(*args)` (newobj false) and NEWOBJ `global.__new__(global, *args)` (true).
  std::function<PickleRef(const std::string& global, const PickleRef& args, bool newobj)> call;
  // BUILD: `obj.__setstate__(state)`, obj being the value on top of the stack. Unset: error.
  std::function<void(const PickleRef& obj, const PickleRef& state)> build;
  // BINPERSID: the object a persistent id stands for. Unset: error.
  std::function<PickleRef(const PickleRef& pid)> persistent_load;
};

// Runs the pickle data[0..size) up to its STOP and returns the value it leaves. `where` names
// the source in every error ("model.pth:archive/data.pkl"); errors are traqpoint user errors
// with the byte offset of the failing opcode.
PickleRef Unpickle(const uint8_t* data, size_t size, const std::string& where,
                   const PickleHooks& hooks);

// For hooks: dict[key] = value with Python's semantics (a repeated str or int key replaces the
// value). No cycle check: for dicts a hook has just made.
void PickleDictSet(const PickleRef& dict, const PickleRef& key, const PickleRef& value);

// For hooks: the error the interpreter throws, naming `where` (and the current opcode's
// offset when called from inside a hook during Unpickle).
[[noreturn]] void PickleFail(const std::string& where, const std::string& message);

}  // namespace traqpoint
