// NumPy object arrays (dtype '|O' in `.npy` files: strings, None, tuples, nested ndarrays and
// NumPy scalars), as in the LoFTR/RDD MegaDepth scene_info files, read with the project's one
// pickle interpreter (util/pickle.h, profile kNumpyObjects). This file holds only the NumPy
// side: what `numpy.core.multiarray._reconstruct` + BUILD, `numpy.dtype` and
// `numpy.core.multiarray.scalar` become. Anything else is a clear error naming the global or
// the opcode and the file.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "traqpoint/data/npy.h"
#include "traqpoint/util/pickle.h"

namespace traqpoint {

using PyValue = PickleValue;
using PyRef = PickleRef;

// An ndarray inside a pickle (PickleValue::Kind::kNative).
class NpyPickleArray : public PickleNative {
 public:
  explicit NpyPickleArray(std::shared_ptr<NpyArray> a) : array(std::move(a)) {}
  std::string TypeName() const override { return "ndarray " + array->describe(); }
  std::vector<PickleRef>* Children() override { return &array->objects; }
  std::shared_ptr<NpyArray> array;
};

// The ndarray a value holds, or nullptr when it is something else.
const NpyArray* AsNpyArray(const PyRef& v);

// int / float / bool, or a one-element numeric ndarray, as a double; throws otherwise.
double PyNumber(const PyRef& v);

// Unpickles data[offset..] (one pickle ending in STOP). `what` names the source in errors.
PyRef Unpickle(const std::string& data, size_t offset, const std::string& what);

}  // namespace traqpoint
