// A small pickle reader (protocols 2-5) for the objects NumPy stores in `.npy` files with
// dtype '|O' (object arrays: strings, None, tuples, nested ndarrays and NumPy scalars), as in
// the LoFTR/RDD MegaDepth scene_info files. Torch-free and without Python: only the opcodes
// and the few globals such files use are understood; anything else is a clear error naming
// the opcode or the global and the file.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "traqpoint/data/npy.h"

namespace traqpoint {

struct PyValue;
using PyRef = std::shared_ptr<PyValue>;

struct PyValue {
  enum class Kind { kNone, kBool, kInt, kFloat, kStr, kBytes, kList, kTuple, kDict, kArray,
                    kGlobal, kObject };
  Kind kind = Kind::kNone;
  bool b = false;
  int64_t i = 0;
  double f = 0;
  std::string s;             // str (UTF-8), bytes, "module.name" of a global, object's class
  std::vector<PyRef> items;  // list / tuple; dict as k0, v0, k1, v1, ...; object: its args
  PyRef state;               // object: the BUILD state
  std::shared_ptr<NpyArray> array;  // kArray: a NumPy array (numeric, string or object)

  PyValue() = default;
  PyValue(const PyValue&) = delete;
  PyValue& operator=(const PyValue&) = delete;
  ~PyValue();  // iterative: deeply nested values must not overflow the stack when freed

  bool is_none() const { return kind == Kind::kNone; }
  bool is_number() const { return kind == Kind::kInt || kind == Kind::kFloat || kind == Kind::kBool; }
  double number() const;     // int/float/bool, or a 1-element numeric array; throws otherwise
  std::string TypeName() const;  // "str", "tuple", "ndarray float64 [3, 3]", ...
};

// Unpickles data[offset..] (one pickle ending in STOP). `what` names the source in errors.
PyRef Unpickle(const std::string& data, size_t offset, const std::string& what);

}  // namespace traqpoint
