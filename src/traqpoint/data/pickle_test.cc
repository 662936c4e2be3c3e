// Regression tests of the pickle reader from fuzzing (fuzz/fuzz_pickle.cc): each input here
// once crashed, leaked or hung it. Pickle opcodes as in Python's Lib/pickletools.py.
#include "traqpoint/data/pickle.h"

#include <gtest/gtest.h>

#include <string>

namespace traqpoint {
namespace {

std::string ErrorOf(const std::string& bytes) {
  try {
    Unpickle(bytes, 0, "test.pkl");
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Pickle, ValidListOfListsStillReads) {
  // [[1], 2]: EMPTY_LIST, MARK, EMPTY_LIST, BININT1 1, APPEND, BININT1 2, APPENDS, STOP
  const PyRef v = Unpickle(std::string("](]K\x01" "aK\x02" "e.", 10), 0, "test.pkl");
  ASSERT_EQ(v->kind, PyValue::Kind::kList);
  ASSERT_EQ(v->items.size(), 2u);
  EXPECT_EQ(v->items[0]->items[0]->i, 1);
}

// Found by fuzz_pickle as a leak: a list appended to itself through the memo made a
// shared_ptr cycle (never freed; a recursive walk of it would not end).
TEST(Pickle, AContainerInsideItselfIsRefused) {
  // EMPTY_LIST, BINPUT 0, BINGET 0, APPEND, STOP
  EXPECT_NE(ErrorOf(std::string("]q\x00h\x00" "a.", 7)).find("cycle"), std::string::npos);
  // The same through a tuple: L = []; T = (L,); L.append(T)
  const std::string via_tuple("]q\x00h\x00\x85" "a.", 8);  // TUPLE1 = 0x85
  EXPECT_NE(ErrorOf(via_tuple).find("cycle"), std::string::npos);
  // And through a dict value: D = {}; D[1] = D
  EXPECT_NE(ErrorOf(std::string("}q\x00K\x01h\x00s.", 9)).find("cycle"), std::string::npos);
  // The error names the source.
  EXPECT_NE(ErrorOf(std::string("]q\x00h\x00" "a.", 7)).find("test.pkl"), std::string::npos);
}

// 300000 nested lists: read and freed without recursing 300000 frames deep.
TEST(Pickle, DeepNestingIsFreedWithoutOverflowingTheStack) {
  const std::string deep = std::string(300000, '(') + std::string(300000, 'l') + ".";
  const PyRef v = Unpickle(deep, 0, "deep.pkl");
  EXPECT_EQ(v->kind, PyValue::Kind::kList);
}

}  // namespace
}  // namespace traqpoint
