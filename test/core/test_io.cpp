#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "propeml/io/io.h"
#include "test_util.h"

namespace propeml {
namespace {

using test::tempDir;

TEST(CsvTable, ColumnsByNameInAnyOrderExtrasIgnored) {
  auto t = CsvTable::parse("# comment\nb, a ,extra\n1, 2.5, x\n\n-3e2,4,y\n", "t.csv");
  ASSERT_TRUE(t) << t.error();
  EXPECT_EQ(t->rows(), 2u);
  EXPECT_TRUE(t->requireColumns({"a", "b"}).ok());
  EXPECT_EQ(t->number(0, "a").value(), 2.5);
  EXPECT_EQ(t->number(1, "b").value(), -300.0);
  EXPECT_EQ(t->line(1), 5);
  EXPECT_EQ(t->text(1, "extra"), "y");
}

TEST(CsvTable, ErrorsNameFileLineAndColumn) {
  auto missing = CsvTable::parse("a,b\n1,2\n", "m.csv");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->requireColumns({"a", "c", "d"}).error(), "m.csv: missing column(s): c, d");

  auto bad = CsvTable::parse("a,b\n1,2\n1,zz\n3,nan\n4,\n", "bad.csv");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->number(1, "b").error(), "bad.csv:3: column 'b': 'zz' is not a number");
  EXPECT_EQ(bad->number(2, "b").error(), "bad.csv:4: column 'b': 'nan' is not finite");
  EXPECT_EQ(bad->number(3, "b").error(), "bad.csv:5: column 'b': empty cell");

  auto ragged = CsvTable::parse("a,b\n1,2\n1,2,3\n", "r.csv");
  ASSERT_FALSE(ragged);
  EXPECT_EQ(ragged.error(), "r.csv:3: 3 cells, the header has 2");
  auto dup = CsvTable::parse("a,a\n", "d.csv");
  ASSERT_FALSE(dup);
  EXPECT_NE(dup.error().find("duplicated column 'a'"), std::string::npos);
  EXPECT_FALSE(CsvTable::parse("\n# only a comment\n", "e.csv"));
  auto none = CsvTable::read("/nonexistent/x.csv");
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().find("/nonexistent/x.csv"), std::string::npos);
}

TEST(CsvReader, GivesTheRowsCsvTableGivesWithTheirLines) {
  const std::string text = "# comment\nb, a ,extra\n1, 2.5, x\n\n  -3e2,4,y \r\n# late comment\n,7,\n";
  const test::TempDir dir;
  const std::string path = dir / "t.csv";
  std::ofstream(path) << text;
  auto table = CsvTable::parse(text, path);
  ASSERT_TRUE(table) << table.error();
  auto opened = CsvReader::open(path);
  ASSERT_TRUE(opened) << opened.error();
  CsvReader* r = &opened.value();
  EXPECT_TRUE(r->requireColumns({"a", "b", "extra"}).ok());
  EXPECT_EQ(r->requireColumns({"a", "c"}).error(), path + ": missing column(s): c");
  const long a = r->column("a"), b = r->column("b"), extra = r->column("extra");
  ASSERT_TRUE(a >= 0 && b >= 0 && extra >= 0);
  EXPECT_EQ(r->column("nope"), -1);
  std::vector<std::string_view> cells;
  std::size_t row = 0;
  while (true) {
    auto more = r->next(cells);
    ASSERT_TRUE(more) << more.error();
    if (!more.value()) break;
    ASSERT_LT(row, table->rows());
    EXPECT_EQ(r->line(), table->line(row));
    EXPECT_EQ(std::string(cells[std::size_t(a)]), table->text(row, "a"));
    EXPECT_EQ(std::string(cells[std::size_t(b)]), table->text(row, "b"));
    EXPECT_EQ(std::string(cells[std::size_t(extra)]), table->text(row, "extra"));
    const auto want = table->number(row, "b");
    const auto got = r->number(cells[std::size_t(b)], "b");
    ASSERT_EQ(got.ok(), want.ok());
    if (want) {
      EXPECT_EQ(got.value(), want.value());
    } else {
      EXPECT_EQ(got.error(), want.error());  // the last row's empty cell
    }
    ++row;
  }
  EXPECT_EQ(row, 3u);
}

TEST(CsvReader, ErrorsAreCsvTables) {
  const test::TempDir dir;
  auto check = [&](const std::string& text, const std::string& column) {
    const std::string path = dir / "e.csv";
    std::ofstream(path) << text;
    auto table = CsvTable::parse(text, path);
    auto r = CsvReader::open(path);
    std::string got, want;
    if (r) {
      CsvReader& reader = r.value();
      std::vector<std::string_view> cells;
      while (true) {
        auto more = reader.next(cells);
        if (!more) {
          got = more.error();
          break;
        }
        if (!more.value()) break;
        const auto v = reader.number(cells[std::size_t(reader.column(column))], column);
        if (!v) {
          got = v.error();
          break;
        }
      }
    } else {
      got = r.error();
    }
    if (table) {
      for (std::size_t row = 0; row < table->rows() && want.empty(); ++row) {
        const auto v = table->number(row, column);
        if (!v) want = v.error();
      }
    } else {
      want = table.error();
    }
    EXPECT_FALSE(got.empty()) << text;
    EXPECT_EQ(got, want) << text;
  };
  check("a,b\n1,2\n1,zz\n", "b");
  check("a,b\n1,2\n3,nan\n", "b");
  check("a,b\n1,2\n4,\n", "b");
  check("a,b\n1,2\n1,1e999\n", "b");
  check("a,b\n1,2\n1,2,3\n", "b");
  check("a,a\n1,2\n", "a");
  check("a,,b\n", "a");
  check("\n# only a comment\n", "a");
  auto none = CsvReader::open("/nonexistent/x.csv");
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error(), "/nonexistent/x.csv: cannot open file");
}

TEST(Paths, JoinAndParent) {
  EXPECT_EQ(parentDirectory("a/b/c.csv"), "a/b");
  EXPECT_EQ(parentDirectory("c.csv"), ".");
  EXPECT_EQ(parentDirectory("/c.csv"), "/");
  EXPECT_EQ(joinPath("a/b", "clouds/x.pcd"), "a/b/clouds/x.pcd");
  EXPECT_EQ(joinPath("a/b", "/abs/x.pcd"), "/abs/x.pcd");
  EXPECT_EQ(joinPath(".", "x.pcd"), "x.pcd");
}

TEST(Pcd, RoundTrip) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  std::vector<Eigen::Vector3f> pts = {{1.5f, -2.25f, 3.0f}, {0, 0, 0}, {100.125f, 7, -1}};
  ASSERT_EQ(savePcd(dir + "/b.pcd", pts).error(), "");
  auto b = loadPcd(dir + "/b.pcd");
  ASSERT_TRUE(b) << b.error();
  EXPECT_EQ(b.value(), pts);
  ASSERT_EQ(savePcd(dir + "/empty.pcd", {}).error(), "");
  auto e = loadPcd(dir + "/empty.pcd");
  ASSERT_TRUE(e) << e.error();
  EXPECT_TRUE(e->empty());
  EXPECT_EQ(savePcd("/nonexistent/dir/x.pcd", pts).error(), "/nonexistent/dir/x.pcd: cannot write PCD file");
}

TEST(Pcd, AsciiWithNaNAndExtraFields) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  const std::string path = dir + "/a.pcd";
  std::ofstream(path) << "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity x y z\nSIZE 4 4 4 4\nTYPE F F F F\n"
                         "COUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
                         "7 1.5 2 3\n8 nan 0 1\n";
  auto r = loadPcd(path);
  ASSERT_TRUE(r) << r.error();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ(r.value()[0], Eigen::Vector3f(1.5f, 2, 3));
  EXPECT_TRUE(std::isnan(r.value()[1].x()));
}

std::string fileWith(const std::string& dir, const std::string& name, const std::string& content) {
  std::ofstream(dir + "/" + name, std::ios::binary) << content;
  return dir + "/" + name;
}

TEST(Pcd, MalformedFilesAreErrors) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  auto missing = loadPcd(dir + "/none.pcd");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().find("cannot open"), std::string::npos);
  {
    std::ofstream(dir + "/junk.pcd") << "this is not a point cloud\n";
  }
  EXPECT_FALSE(loadPcd(dir + "/junk.pcd"));
  {
    std::ofstream(dir + "/noxyz.pcd") << "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity\nSIZE 4\nTYPE F\nCOUNT 1\n"
                                         "WIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n5\n";
  }
  auto noxyz = loadPcd(dir + "/noxyz.pcd");
  ASSERT_FALSE(noxyz);
  EXPECT_NE(noxyz.error().find("x, y, z"), std::string::npos);

  const std::string hdr = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100\nHEIGHT 1\nPOINTS 100\n";
  const std::string hdr1 = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\n";
  struct Case {
    const char* name;
    std::string content;
    const char* message;
  };
  const Case cases[] = {
      {"truncated_binary", hdr + "DATA binary\nabc", "shorter than its POINTS"},
      {"truncated_ascii", hdr + "DATA ascii\n1 2 3\n", "shorter than its POINTS"},
      {"bad_ascii", hdr1 + "DATA ascii\n1 2 x\n", "'x' is not a number"},
      {"short_ascii_line", hdr1 + "DATA ascii\n1 2\n", "2 values, expected 3"},
      {"bad_encoding", hdr + "DATA zip\n", "unknown data encoding"},
      {"no_data", hdr, "no DATA line"},
      {"bad_size", "FIELDS x y z\nSIZE 4 3 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n", "bad size '3'"},
      {"mismatch", "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n", "differ in length"},
      {"points_vs_width", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nPOINTS 2\nDATA ascii\n", "WIDTH x HEIGHT"},
      {"compressed_truncated", hdr + "DATA binary_compressed\n\x01\x02", "truncated"},
      {"compressed_sizes", hdr + "DATA binary_compressed\n" + std::string("\x04\0\0\0\x10\0\0\0abcd", 12), "does not match"},
      {"compressed_corrupt", hdr + "DATA binary_compressed\n" + std::string("\x04\0\0\0\xb0\x04\0\0\xff\xff\xff\xff", 12),
       "corrupt"},
      {"compressed_ratio", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 100000000\nDATA binary_compressed\n" +
                               std::string("\x04\0\0\0" "\x00\x8c\x86\x47" "abcd", 12),  // 4 bytes claiming 1.2e9
       "impossible compression ratio"},
      {"huge_points", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1000000000000\nDATA binary\n", "shorter"},
  };
  for (const Case& c : cases) {
    auto r = loadPcd(fileWith(dir, std::string(c.name) + ".pcd", c.content));
    ASSERT_FALSE(r) << c.name;
    EXPECT_NE(r.error().find(c.message), std::string::npos) << c.name << ": " << r.error();
    EXPECT_NE(r.error().find(c.name), std::string::npos) << "the message names the file: " << r.error();
  }
}

// --- the propeml_features tool, end to end ---------------------------------------

std::string run(const std::string& args, int* status) {
  const std::string cmd = std::string(PROPEML_FEATURES_EXE) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && std::fgets(buf, sizeof(buf), p)) out += buf;
  const int rc = p ? pclose(p) : -1;
  *status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return out;
}

using test::readFile;

TEST(FeaturesTool, GeneratedTunnelThenTheSameScansFromPcdFiles) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  int rc = 0;
  const std::string out = run("--write-scans " + dir + "/scans --csv " + dir + "/gen.csv", &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("link"), std::string::npos);
  const std::string gen = readFile(dir + "/gen.csv");
  auto table = CsvTable::parse(gen, "gen.csv");
  ASSERT_TRUE(table) << table.error();
  ASSERT_EQ(table->rows(), 5u);
  EXPECT_EQ(table->number(0, "strictly_visible").value(), 1.0);      // straight drift
  EXPECT_EQ(table->number(2, "strictly_not_visible").value(), 1.0);  // around the corner
  EXPECT_GT(table->number(4, "n_unknown").value(), 0.0);             // into unseen rock

  // The scans written as PCD + scans.csv rebuild exactly the same map.
  const std::string again = run("--scans " + dir + "/scans/scans.csv --csv " + dir + "/pcd.csv", &rc);
  ASSERT_EQ(rc, 0) << again;
  EXPECT_EQ(readFile(dir + "/pcd.csv"), gen);
}

TEST(FeaturesTool, BadInputGivesAClearErrorAndStatus) {
  const auto tmp = tempDir();
  const std::string out_csv = tmp / "x.csv";  // refused runs must not write it
  int rc = 0;
  std::string out = run("--resolution 0.05", &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_NE(out.find("map.resolution_m = 0.05"), std::string::npos) << out;
  out = run("--link 1,2,3", &rc);
  EXPECT_EQ(rc, 2);
  out = run("--scans /nonexistent/scans.csv", &rc);
  EXPECT_EQ(rc, 1);
  EXPECT_NE(out.find("/nonexistent/scans.csv"), std::string::npos) << out;
  out = run("--scan /nonexistent/a.pcd@0,0,0", &rc);
  EXPECT_EQ(rc, 1);
  // a mission has its own carrier: a second one on the command line is refused, not ignored
  out = run(std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1 --out " + out_csv + " --frequency-hz 5e9", &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_NE(out.find("carrier_frequency_hz"), std::string::npos) << out;
  out = run("/nonexistent/mission --out " + out_csv, &rc);
  EXPECT_EQ(rc, 1);
  EXPECT_NE(out.find("/nonexistent/mission/mission.yaml"), std::string::npos) << out;
  EXPECT_FALSE(std::ifstream(out_csv).good());
  // tx == rx: reported, the other links still printed, status 1.
  out = run("--quiet --link 1,0,1,1,0,1 --link 1,0,1,10,0,1", &rc);
  EXPECT_EQ(rc, 1);
  EXPECT_NE(out.find("min_link_distance_m"), std::string::npos) << out;
  EXPECT_NE(out.find("\n1,1,0,1,10,0,1,"), std::string::npos) << out;
}

}  // namespace
}  // namespace propeml
