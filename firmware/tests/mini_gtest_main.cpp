// main() of the fallback harness (tests/mini_gtest.hpp).
#include "mini_gtest.hpp"

int main() { return mini_gtest::run_all(); }
