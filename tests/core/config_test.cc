#include "core/config.h"

#include <gtest/gtest.h>

#include "tests/testing/testing.h"

namespace m23 {
namespace {

struct Options {
  int views = 4;
  double noise_deg = 1.0;
  std::string scene = "bumpy";
  bool verbose = false;
  std::vector<double> position = {0, 0, 0};
};

Status Load(const std::string& text, Options* options) {
  M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromString(text, "rig.toml"));
  ConfigSection s = doc->Root().Section("simulate");
  s.Read("views", &options->views);
  s.Read("noise_deg", &options->noise_deg);
  s.Read("scene", &options->scene);
  s.Read("verbose", &options->verbose);
  s.Read("position", &options->position);
  return doc->Finish();
}

// An option struct that lists its fields once gets both its TOML reading and its JSON from it.
struct Listed {
  int views = 4;
  double noise_deg = 1.0;
  std::string scene = "bumpy";
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("views", self.views, Opt().AtLeast(1).Help("views"));
    visit("noise_deg", self.noise_deg, Opt().AtLeast(0).Help("noise, degrees"));
    visit("scene", self.scene, Opt().OneOf({"bumpy", "cube"}).Help("scene"));
  }
};

TEST(Config, OptionFieldsAreReadAndWrittenFromOneList) {
  auto doc = ConfigDocument::FromString("[simulate]\nviews = 7\nscene = \"cube\"\n", "<test>");
  ASSERT_TRUE(doc.ok());
  Listed o;
  ReadOptionFields((*doc)->Root().Section("simulate"), &o);
  ASSERT_TRUE((*doc)->Finish().ok());
  EXPECT_EQ(o.views, 7);
  EXPECT_EQ(o.scene, "cube");
  EXPECT_EQ(OptionFieldsToJson(o), (Json{{"views", 7}, {"noise_deg", 1.0}, {"scene", "cube"}}));
  // A key the list does not name stays unread, so Finish() reports it.
  auto typo = ConfigDocument::FromString("[simulate]\nnoise = 2\n", "<test>");
  ASSERT_TRUE(typo.ok());
  ReadOptionFields((*typo)->Root().Section("simulate"), &o);
  EXPECT_NE((*typo)->Finish().message().find("simulate.noise"), std::string::npos);
}

TEST(Config, ReadsTypedFieldsAndKeepsDefaults) {
  Options o;
  ASSERT_TRUE(Load("[simulate]\nviews = 6\nnoise_deg = 2\nposition = [1, 2.5, -3]\n", &o).ok());
  EXPECT_EQ(o.views, 6);
  EXPECT_DOUBLE_EQ(o.noise_deg, 2.0);  // an integer is accepted for a number
  EXPECT_EQ(o.scene, "bumpy");         // absent: default kept
  EXPECT_EQ(o.position, (std::vector<double>{1, 2.5, -3}));
}

TEST(Config, WrongTypeNamesFileLineAndField) {
  Options o;
  const Status s = Load("[simulate]\nviews = 6\nscene = 3\n", &o);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_EQ(s.message(), "rig.toml:3:9: field 'simulate.scene': expected a string, got an integer (3)");
}

TEST(Config, UnknownFieldIsAnError) {
  Options o;
  const Status s = Load("[simulate]\nveiws = 6\n", &o);
  EXPECT_EQ(s.message(), "rig.toml:2:9: unknown field 'simulate.veiws'");
  const Status t = Load("[simulat]\nviews = 6\n", &o);
  EXPECT_NE(t.message().find("unknown field 'simulat'"), std::string::npos) << t.message();
}

TEST(Config, SyntaxErrorNamesLine) {
  Options o;
  const Status s = Load("[simulate]\nviews = = 6\n", &o);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_EQ(s.message().rfind("rig.toml:2:", 0), 0u) << s.message();
}

TEST(Config, ArrayElementOfWrongType) {
  Options o;
  const Status s = Load("[simulate]\nposition = [1, \"a\", 3]\n", &o);
  EXPECT_NE(s.message().find("field 'simulate.position': element 1: expected a number"), std::string::npos)
      << s.message();
}

TEST(Config, MissingFileIsNotFound) {
  const auto doc = ConfigDocument::FromFile(testing::MakeTempDir("config") / "absent.toml");
  EXPECT_EQ(doc.status().code(), StatusCode::kNotFound);
  EXPECT_NE(doc.status().message().find("absent.toml"), std::string::npos);
}

// [[rings]] tables are read one by one with their own field names; a typo inside one is still
// an unknown field, named with its index.
TEST(Config, ArrayOfTablesReadsEachAndNamesTheElement) {
  const std::string text = "[[rings]]\ncount = 12\n[[rings]]\ncount = 8\nchannels = [1, 2]\n";
  auto doc = ConfigDocument::FromString(text, "rig.toml").value();
  std::vector<int> counts;
  std::vector<int> channels;
  for (ConfigSection ring : doc->Root().Sections("rings")) {
    int count = 0;
    ring.Read("count", &count);
    ring.Read("channels", &channels);
    counts.push_back(count);
  }
  EXPECT_TRUE(doc->Finish().ok());
  EXPECT_EQ(counts, (std::vector<int>{12, 8}));
  EXPECT_EQ(channels, (std::vector<int>{1, 2}));

  auto typo = ConfigDocument::FromString("[[rings]]\ncount = 12\n[[rings]]\ncuont = 8\n", "rig.toml").value();
  for (ConfigSection ring : typo->Root().Sections("rings")) {
    int count = 0;
    ring.Read("count", &count);
  }
  EXPECT_EQ(typo->Finish().message(), "rig.toml:4:9: unknown field 'rings[1].cuont'");

  auto not_tables = ConfigDocument::FromString("rings = 3\n", "rig.toml").value();
  EXPECT_TRUE(not_tables->Root().Sections("rings").empty());
  EXPECT_NE(not_tables->Finish().message().find("expected an array of tables"), std::string::npos);
}

}  // namespace
}  // namespace m23
