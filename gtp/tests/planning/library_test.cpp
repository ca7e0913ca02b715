// The paper's library scenario (examples/library) planned through the real search.
#include "planning/planning_util.hpp"

namespace hatp::gtp {
namespace {

test::Geo library(AdapterOptions o = {}) {
  return test::load(test::source("examples/library/library.hatp"),
                    test::source("examples/library/problem.hatp"),
                    test::sceneFile("examples/library/scene.json"), o);
}

TEST(Library, HandsTheBookToTheMember) {
  test::Geo g = library();
  const GeometricSnapshot before = g.world->snapshot();
  SearchResult r = test::plan(g, "BringBook(book1, H1)");
  EXPECT_EQ(test::actions(*g.model, r),
            "Navigate(PR2, entrance, table_side) Pick(PR2, book1, table1) "
            "Navigate(PR2, table_side, member_side) Give(PR2, book1, H1)");
  EXPECT_EQ(g.world->snapshot(), before) << "backtracking restores the world";
}

}  // namespace
}  // namespace hatp::gtp
