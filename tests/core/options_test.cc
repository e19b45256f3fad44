#include "core/options.h"

#include <gtest/gtest.h>

#include "core/config.h"

namespace m23 {
namespace {

struct Knobs {
  double sigma_deg = 4;
  int levels = 3;
  std::string method = "a";
  bool verbose = false;
  int threads = 0;
  std::vector<double> origin = {0, 0, 0};  // set by the caller
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("sigma_deg", self.sigma_deg, Opt().Above(0).Below(90).Flag("--sigma").Help("blur, degrees"));
    visit("levels", self.levels, Opt().In(1, 8).Help("levels"));
    visit("method", self.method, Opt().OneOf({"a", "b", "c"}).Help("how"));
    visit("verbose", self.verbose, Opt().Help("talk"));
    visit("threads", self.threads, Opt().AtLeast(0).Untracked().Help("threads"));
    visit("origin", self.origin, Opt().Runtime());
  }
};

TEST(Options, ExpectedReadsAsTheBounds) {
  EXPECT_EQ(Opt().Above(0).AtMost(90).Expected(), "in (0, 90]");
  EXPECT_EQ(Opt().In(1, 8).Expected(), "in [1, 8]");
  EXPECT_EQ(Opt().AtLeast(0).Expected(), ">= 0");
  EXPECT_EQ(Opt().Below(1).Expected(), "< 1");
  EXPECT_EQ(Opt().OneOf({"l2", "robust"}).Expected(), "'l2' or 'robust'");
  EXPECT_EQ(Opt().OneOf({"a", "b", "c"}).Expected(), "one of 'a', 'b' or 'c'");
  EXPECT_EQ(Opt().Expected(), "");
}

TEST(Options, BoundsAreExactAtTheirEdgesAndRefuseNonFinite) {
  const Opt open = Opt().Above(0).Below(90);
  EXPECT_FALSE(open.Admits(0.0));
  EXPECT_TRUE(open.Admits(1e-12));
  EXPECT_FALSE(open.Admits(90.0));
  const Opt closed = Opt().In(1, 8);
  EXPECT_TRUE(closed.Admits(1.0));
  EXPECT_TRUE(closed.Admits(8.0));
  EXPECT_FALSE(closed.Admits(8.000001));
  EXPECT_FALSE(Opt().Admits(std::numeric_limits<double>::infinity()));
  EXPECT_FALSE(Opt().AtLeast(0).Admits(std::nan("")));
}

TEST(Options, CheckNamesTheFirstFieldOutOfBoundsAndWhatItGot) {
  Knobs k;
  EXPECT_TRUE(CheckOptionFields(k).ok());
  k.sigma_deg = 90;
  EXPECT_EQ(CheckOptionFields(k).message(), "sigma_deg: must be in (0, 90), got 90.0");
  k.sigma_deg = 4;
  k.levels = 9;
  EXPECT_EQ(CheckOptionFields(k).message(), "levels: must be in [1, 8], got 9");
  k.levels = 3;
  k.method = "d";
  EXPECT_EQ(CheckOptionFields(k).message(), "method: must be one of 'a', 'b' or 'c', got 'd'");
  k.method = "c";
  k.threads = -1;
  EXPECT_EQ(CheckOptionFields(k).code(), StatusCode::kInvalidInput);
  k.threads = 0;
  k.origin = {std::nan(""), 0, 0};  // runtime fields are the caller's: not checked
  EXPECT_TRUE(CheckOptionFields(k).ok());
}

TEST(Options, JsonLeavesOutRuntimeFieldsAndForStampsTheUntrackedOnes) {
  const Knobs k;
  const Json all = OptionFieldsToJson(k);
  EXPECT_EQ(all, (Json{{"sigma_deg", 4.0}, {"levels", 3}, {"method", "a"}, {"verbose", false}, {"threads", 0}}));
  Json stamp = all;
  stamp.erase("threads");
  EXPECT_EQ(OptionFieldsToJson(k, OptionFieldsJson::kTrackedOnly), stamp);
}

TEST(Options, ConfigReadsTheTableAndNotItsRuntimeFields) {
  auto doc = ConfigDocument::FromString("[k]\nsigma_deg = 7.5\nmethod = \"b\"\norigin = [1, 2, 3]\n", "<test>");
  ASSERT_TRUE(doc.ok());
  Knobs k;
  ReadOptionFields((*doc)->Root().Section("k"), &k);
  EXPECT_DOUBLE_EQ(k.sigma_deg, 7.5);
  EXPECT_EQ(k.method, "b");
  EXPECT_EQ(k.origin, (std::vector<double>{0, 0, 0}));
  // `origin` is not a user's key: Finish() reports it as unknown.
  EXPECT_NE((*doc)->Finish().message().find("unknown field 'k.origin'"), std::string::npos);
}

TEST(Options, DescribeAndCoverage) {
  const Knobs k;
  const std::vector<OptionFieldInfo> fields = DescribeOptionFields(k);
  ASSERT_EQ(fields.size(), 5u);  // origin is the caller's
  EXPECT_EQ(fields[0].key, "sigma_deg");
  EXPECT_EQ(fields[0].spec.flag(), "--sigma");
  EXPECT_EQ(fields[0].value, Json(4.0));
  EXPECT_FALSE(fields[4].spec.tracked());
  EXPECT_EQ(TableSize(k), kMemberCount<Knobs>);
  EXPECT_EQ(kMemberCount<Knobs>, 6u);
}

// A member left out of the table is found, wherever it lies (here where padding would be).
struct Forgotten {
  double a = 0;
  int b = 0;
  int forgotten = 0;
  double c = 0;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("a", self.a, Opt());
    visit("b", self.b, Opt());
    visit("c", self.c, Opt());
  }
};

struct Nested {
  Knobs knobs;
  std::string name;
  std::vector<std::string> names;
  bool flag = false;
};

TEST(Options, AMemberMissingFromTheTableIsFound) {
  EXPECT_EQ(kMemberCount<Forgotten>, 4u);
  EXPECT_EQ(TableSize(Forgotten{}), 3u);
  EXPECT_EQ(kMemberCount<Nested>, 4u);  // a nested option struct counts as one member
}

}  // namespace
}  // namespace m23
