#pragma once
/// @file propeml/io/io.h
/// File input/output of the core: PCD point clouds and header-addressed CSV.

#include <Eigen/Core>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "propeml/common/expected.h"

namespace propeml {

/// Reads the x, y, z fields of a PCL PCD file (ascii, binary or
/// binary_compressed). Points are returned as stored (NaN included: the map
/// drops and counts them).
Expected<std::vector<Eigen::Vector3f>> loadPcd(const std::string& path);

/// Writes points as a binary PCD file (fields x y z), atomically (temp +
/// rename). Fails with "<path>: cannot write PCD file".
Expected<void> savePcd(const std::string& path, const std::vector<Eigen::Vector3f>& points);

class CsvReader;

/// A CSV table with a header row. Columns are addressed by name, so column
/// order is free and extra columns are ignored. Cells are separated by
/// commas and trimmed of surrounding blanks; quoting is not supported.
/// Blank lines and lines starting with '#' are skipped.
class CsvTable {
 public:
  /// Reads `path`. Fails with "<path>: ..." on an unreadable file, an empty
  /// file or a duplicated column; a row with a different cell count than the
  /// header fails with "<path>:<line>: ...".
  static Expected<CsvTable> read(const std::string& path);
  /// Parses text (for tests); `name` stands for the path in messages.
  static Expected<CsvTable> parse(const std::string& text, const std::string& name);
  /// Every row of `reader` (its errors as they are).
  static Expected<CsvTable> fromReader(Expected<CsvReader> reader);

  const std::string& name() const { return name_; }
  std::size_t rows() const { return cells_.size(); }
  bool has(const std::string& column) const { return index_.count(column) > 0; }
  /// Fails naming the file and the missing columns:
  /// "<path>: missing column(s): c, d".
  Expected<void> requireColumns(const std::vector<std::string>& columns) const;
  /// Line number in the file (1-based) of data row r.
  int line(std::size_t r) const { return lines_[r]; }
  /// Cell text; `column` must exist (requireColumns first).
  const std::string& text(std::size_t r, const std::string& column) const;
  /// Cell as a finite number; fails with "<path>:<line>: column '<c>': ...".
  Expected<double> number(std::size_t r, const std::string& column) const;

 private:
  std::string name_;
  std::map<std::string, std::size_t> index_;
  std::vector<std::vector<std::string>> cells_;
  std::vector<int> lines_;
};

/// A CSV file read row by row (files too big for CsvTable: no row is kept).
/// The same format and errors as CsvTable: a header row, cells separated by
/// commas and trimmed, blank and '#' lines skipped, every row as wide as the
/// header.
class CsvReader {
 public:
  /// Opens `path` and reads its header. Fails with "<path>: ..." on an
  /// unreadable file, an empty file or a bad header.
  static Expected<CsvReader> open(const std::string& path);
  /// Reads `text` (CsvTable::parse); `name` stands for the path in messages.
  static Expected<CsvReader> fromText(const std::string& text, const std::string& name);

  const std::string& name() const { return name_; }
  /// Index of a column, -1 if none.
  long column(const std::string& name) const;
  /// As CsvTable::requireColumns.
  Expected<void> requireColumns(const std::vector<std::string>& columns) const;
  /// The next data row: true and its cells (views into the reader's line,
  /// valid until the next call), false at the end of the file. Fails with
  /// "<path>:<line>: ..." on a row of another width or a read error.
  Expected<bool> next(std::vector<std::string_view>& cells);
  /// Line number in the file (1-based) of the row next() gave last.
  int line() const { return line_; }
  /// A cell of that row as a finite number, as CsvTable::number (the same
  /// parse and messages: "<path>:<line>: column '<c>': ...").
  Expected<double> number(std::string_view cell, const std::string& column) const;
  /// The header: column name -> index.
  const std::map<std::string, std::size_t>& columns() const { return index_; }

 private:
  std::string name_;
  /// The header, from the stream's first data line.
  static Expected<CsvReader> withHeader(CsvReader r);

  std::unique_ptr<std::istream> in_;
  std::unique_ptr<char[]> buffer_;
  std::map<std::string, std::size_t> index_;
  std::size_t width_ = 0;
  std::string text_;
  int line_ = 0;
};

/// Writes `bytes` to `path` atomically: to `path`.tmp, then renamed over
/// `path` (a reader never sees half a file; the old file stays on failure).
/// Fails with "<path>: cannot write" / "<path>: cannot replace".
Expected<void> writeFileAtomically(const std::string& path, const std::string& bytes);

/// `s` without its leading and trailing spaces, tabs and carriage returns.
std::string trim(const std::string& s);

/// `v` with `decimals` digits after the point (std::fixed), for messages.
std::string formatFixed(double v, int decimals);

/// "(x, y, z)" with `significant` significant digits each (the stream's
/// default 6, e.g. "(1.5, -2, 0.333333)"), for messages.
std::string formatPoint(const Eigen::Vector3d& p, int significant = 6);
/// "(x, y, z)" with `decimals` digits after the point each (formatFixed).
std::string formatPointFixed(const Eigen::Vector3d& p, int decimals);

/// Directory part of a path ("" -> ".").
std::string parentDirectory(const std::string& path);
/// `relative` resolved against `directory` unless it is absolute.
std::string joinPath(const std::string& directory, const std::string& relative);

}  // namespace propeml
