// Tests of the shared pickle interpreter: one allow-list with a profile per reader, hooks for
// everything that builds objects, Python's dict semantics and bounded inputs. Opcodes as in
// Python's Lib/pickletools.py.
#include "traqpoint/util/pickle.h"

#include <gtest/gtest.h>

#include <string>

namespace traqpoint {
namespace {

PickleRef RunPickle(const std::string& bytes, PickleProfile profile, const PickleHooks* hooks = nullptr) {
  PickleHooks h;
  if (hooks) h = *hooks;
  h.profile = profile;
  return Unpickle(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "t.pkl", h);
}

std::string ErrorOf(const std::string& bytes, PickleProfile profile,
                    const PickleHooks* hooks = nullptr) {
  try {
    RunPickle(bytes, profile, hooks);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// GLOBAL 'module\nname\n' followed by EMPTY_TUPLE, REDUCE, STOP.
std::string CallOf(const std::string& module, const std::string& name) {
  return "c" + module + "\n" + name + "\n)R.";
}

TEST(PickleInterpreter, EachReaderHasItsOwnAllowList) {
  for (const auto& g : PickleAllowList(PickleProfile::kTorchCheckpoint))
    EXPECT_FALSE(IsAllowedPickleGlobal(PickleProfile::kNumpyObjects, g)) << g;
  EXPECT_TRUE(IsAllowedPickleGlobal(PickleProfile::kTorchCheckpoint, "torch._utils._rebuild_tensor_v2"));
  EXPECT_TRUE(IsAllowedPickleGlobal(PickleProfile::kNumpyObjects, "numpy.core.multiarray._reconstruct"));
  // The classic payloads are refused when the pickle names them, before any call.
  for (auto profile : {PickleProfile::kNumpyObjects, PickleProfile::kTorchCheckpoint}) {
    for (const char* m : {"os", "posix", "builtins", "subprocess"}) {
      const std::string e = ErrorOf(CallOf(m, "system"), profile);
      EXPECT_NE(e.find("unsupported Python global '" + std::string(m) + ".system'"),
                std::string::npos) << e;
      EXPECT_NE(e.find("t.pkl"), std::string::npos) << e;
    }
  }
  // A NumPy global inside a checkpoint is refused too, and a torch one inside scene_info.
  EXPECT_NE(ErrorOf(CallOf("numpy", "dtype"), PickleProfile::kTorchCheckpoint).find("numpy.dtype"),
            std::string::npos);
  EXPECT_NE(ErrorOf(CallOf("collections", "OrderedDict"), PickleProfile::kNumpyObjects)
                .find("collections.OrderedDict"),
            std::string::npos);
}

TEST(PickleInterpreter, AllowedGlobalsReachOnlyTheReadersHooks) {
  // Without a hook, even an allowed global cannot be called.
  EXPECT_NE(ErrorOf(CallOf("collections", "OrderedDict"), PickleProfile::kTorchCheckpoint)
                .find("cannot call 'collections.OrderedDict'"),
            std::string::npos);
  PickleHooks hooks;
  std::string called;
  hooks.call = [&](const std::string& g, const PickleRef& args, bool newobj) {
    called = g + (newobj ? " new" : " call") + " " + std::to_string(args->items.size());
    return MakePickleValue(PickleValue::Kind::kDict);
  };
  const PickleRef v = RunPickle(CallOf("collections", "OrderedDict"), PickleProfile::kTorchCheckpoint, &hooks);
  EXPECT_EQ(v->kind, PickleValue::Kind::kDict);
  EXPECT_EQ(called, "collections.OrderedDict call 0");
  // NEWOBJ (0x81) goes to the same hook.
  RunPickle("ccollections\nOrderedDict\n)\x81.", PickleProfile::kTorchCheckpoint, &hooks);
  EXPECT_EQ(called, "collections.OrderedDict new 0");
  // BUILD and persistent ids need their hooks.
  EXPECT_NE(ErrorOf("}}b.", PickleProfile::kTorchCheckpoint).find("BUILD on a dict"), std::string::npos);
  EXPECT_NE(ErrorOf("NQ.", PickleProfile::kTorchCheckpoint).find("persistent ids are not allowed"),
            std::string::npos);
  // A hook's own error names the file and the opcode's byte offset.
  hooks.call = [](const std::string&, const PickleRef&, bool) -> PickleRef {
    PickleFail("t.pkl", "no thanks");
  };
  EXPECT_NE(ErrorOf(CallOf("collections", "OrderedDict"), PickleProfile::kTorchCheckpoint, &hooks)
                .find("t.pkl: no thanks (pickle byte 26)"),
            std::string::npos);
}

TEST(PickleInterpreter, DictsKeepPythonSemantics) {
  // {'a': 1, 'b': 2, 'a': 3} via MARK ... DICT: 'a' keeps its first position with value 3.
  const std::string bytes = std::string("(\x8c\x01" "aK\x01\x8c\x01" "bK\x02\x8c\x01" "aK\x03" "d.", 19);
  const PickleRef d = RunPickle(bytes, PickleProfile::kNumpyObjects);
  ASSERT_EQ(d->kind, PickleValue::Kind::kDict);
  ASSERT_EQ(d->dict_size(), 2u);
  EXPECT_EQ(d->items[0]->s, "a");
  EXPECT_EQ(d->items[1]->i, 3);
  EXPECT_EQ(d->items[3]->i, 2);
}

TEST(PickleInterpreter, HostileLengthsAndIndicesAreBounded) {
  // BINUNICODE of 4 GiB in a 6-byte file, LONG_BINGET of an unset index, MARK-less TUPLE,
  // an unknown opcode, protocol 6.
  EXPECT_NE(ErrorOf(std::string("X\xff\xff\xff\xff.", 6), PickleProfile::kNumpyObjects).find("truncated"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string("j\xff\xff\xff\xff.", 6), PickleProfile::kNumpyObjects).find("memo index"),
            std::string::npos);
  EXPECT_NE(ErrorOf("t.", PickleProfile::kNumpyObjects).find("MARK missing"), std::string::npos);
  EXPECT_NE(ErrorOf("\xff.", PickleProfile::kNumpyObjects).find("unsupported pickle opcode 0xff"),
            std::string::npos);
  EXPECT_NE(ErrorOf("\x80\x06N.", PickleProfile::kNumpyObjects).find("protocol 6"), std::string::npos);
  // TUPLE2 may not reach below the current MARK.
  EXPECT_NE(ErrorOf("N(N\x86.", PickleProfile::kNumpyObjects).find("underflow"), std::string::npos);
  // APPEND to a dict, SETITEM on a list.
  EXPECT_NE(ErrorOf("}Na.", PickleProfile::kNumpyObjects).find("APPEND(S) to a dict"), std::string::npos);
  EXPECT_NE(ErrorOf("]NNs.", PickleProfile::kNumpyObjects).find("SETITEM(S) on a list"), std::string::npos);
}

}  // namespace
}  // namespace traqpoint
