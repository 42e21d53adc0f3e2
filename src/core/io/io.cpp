#include "propeml/io/io.h"

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <sstream>

namespace propeml {

// ---------------------------------------------------------------------------
// PCD (PCL's point cloud format), read without PCL: PCL 1.13's reader crashes
// on some malformed files, and a bad file must be an error, never a crash.

namespace {

struct PcdField {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  std::size_t offset = 0;  // in a packed (binary) record
};

/// "<path>: <what>", the message of a file that cannot be read.
std::string fileError(const std::string& path, const std::string& what) { return path + ": " + what; }

double readValue(const unsigned char* p, const PcdField& f) {
  switch (f.type) {
    case 'F':
      if (f.size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      } else {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I':
      switch (f.size) {
        case 1: return double(*reinterpret_cast<const std::int8_t*>(p));
        case 2: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::int64_t v; std::memcpy(&v, p, 8); return double(v); }
      }
    default:  // 'U'
      switch (f.size) {
        case 1: return double(*p);
        case 2: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::uint64_t v; std::memcpy(&v, p, 8); return double(v); }
      }
  }
}

/// LZF decompression (the codec of PCD binary_compressed), bounds-checked.
bool lzfDecompress(const unsigned char* in, std::size_t in_len, unsigned char* out, std::size_t out_len) {
  std::size_t ip = 0, op = 0;
  while (ip < in_len) {
    unsigned ctrl = in[ip++];
    if (ctrl < 32) {  // literal run of ctrl + 1 bytes
      const std::size_t n = ctrl + 1;
      if (ip + n > in_len || op + n > out_len) return false;
      std::memcpy(out + op, in + ip, n);
      ip += n;
      op += n;
    } else {  // back reference
      std::size_t len = ctrl >> 5;
      if (len == 7) {
        if (ip >= in_len) return false;
        len += in[ip++];
      }
      if (ip >= in_len) return false;
      const std::size_t back = ((ctrl & 0x1f) << 8) + in[ip++] + 1;
      len += 2;
      if (back > op || op + len > out_len) return false;
      for (std::size_t i = 0; i < len; ++i, ++op) out[op] = out[op - back];
    }
  }
  return op == out_len;
}

}  // namespace

namespace {

using PcdPoints = std::vector<Eigen::Vector3f>;

/// The header's keyword values as written, before they are checked together.
struct PcdHeaderKeys {
  std::vector<std::string> names;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  std::size_t width = 0, height = 1, points = 0;
  bool have_points = false, have_width = false;
  std::string data;  // the DATA encoding; empty until the DATA line
};

/// The checked header: the fields' packed layout and where the body starts.
struct PcdHeader {
  std::vector<PcdField> fields;
  std::size_t points = 0;
  std::size_t record_size = 0;
  std::string data;
  std::size_t body_start = 0;  // offset of the first byte after the DATA line (at most the file's size)
  int header_lines = 0;        // lines up to and including DATA
  std::size_t xyz[3] = {0, 0, 0};  // indices of the x, y and z fields
};

/// A whole decimal number of `v` in [lo, hi].
bool parseInteger(const std::string& v, long long lo, long long hi, long long& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtoll(v.c_str(), &end, 10);
  return !v.empty() && *end == '\0' && errno == 0 && out >= lo && out <= hi;
}

/// One header line's keyword and values into `keys`.
Expected<void> readPcdHeaderLine(const std::string& path, const std::string& key, const std::vector<std::string>& vals,
                                 int line_no, PcdHeaderKeys& keys) {
  using Result = Expected<void>;
  const std::string where = "header line " + std::to_string(line_no) + " (" + key + "): ";
  long long n = 0;
  if (key == "VERSION" || key == "VIEWPOINT") {
    // points are in the map frame already; the viewpoint is not used
  } else if (key == "FIELDS" || key == "COLUMNS") {
    for (const auto& v : vals) keys.names.push_back(v);
  } else if (key == "SIZE") {
    for (const auto& v : vals) {
      if (!parseInteger(v, 1, 8, n) || (n != 1 && n != 2 && n != 4 && n != 8)) {
        return Result::failure(fileError(path, where + "bad size '" + v + "'"));
      }
      keys.sizes.push_back(int(n));
    }
  } else if (key == "TYPE") {
    for (const auto& v : vals) {
      if (v.size() != 1 || (v[0] != 'F' && v[0] != 'I' && v[0] != 'U')) {
        return Result::failure(fileError(path, where + "bad type '" + v + "'"));
      }
      keys.types.push_back(v[0]);
    }
  } else if (key == "COUNT") {
    for (const auto& v : vals) {
      if (!parseInteger(v, 1, 1 << 20, n)) return Result::failure(fileError(path, where + "bad count '" + v + "'"));
      keys.counts.push_back(int(n));
    }
  } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
    if (vals.size() != 1 || !parseInteger(vals[0], 0, 1LL << 40, n)) {
      return Result::failure(fileError(path, where + "bad value"));
    }
    if (key == "WIDTH") {
      keys.width = std::size_t(n);
      keys.have_width = true;
    } else if (key == "HEIGHT") {
      keys.height = std::size_t(n);
    } else {
      keys.points = std::size_t(n);
      keys.have_points = true;
    }
  } else if (key == "DATA") {
    if (vals.size() != 1 || (vals[0] != "ascii" && vals[0] != "binary" && vals[0] != "binary_compressed")) {
      return Result::failure(fileError(path, where + "unknown data encoding"));
    }
    keys.data = vals[0];
  } else {
    return Result::failure(
        fileError(path, "not a PCD file (unexpected '" + key + "' on line " + std::to_string(line_no) + ")"));
  }
  return Result::success();
}

/// The fields' types, sizes and counts checked together, and their packed
/// layout; the point count from POINTS or WIDTH x HEIGHT.
Expected<void> layOutPcdFields(const std::string& path, PcdHeaderKeys keys, PcdHeader& h) {
  using Result = Expected<void>;
  for (const auto& name : keys.names) h.fields.push_back({name});
  if (h.fields.empty()) return Result::failure(fileError(path, "PCD header has no FIELDS"));
  if (keys.counts.empty()) keys.counts.assign(h.fields.size(), 1);
  if (keys.sizes.size() != h.fields.size() || keys.types.size() != h.fields.size() ||
      keys.counts.size() != h.fields.size()) {
    return Result::failure(fileError(path, "PCD header: FIELDS, SIZE, TYPE and COUNT differ in length"));
  }
  if (!keys.have_points) {
    if (!keys.have_width) return Result::failure(fileError(path, "PCD header has neither POINTS nor WIDTH"));
    h.points = keys.width * keys.height;
  } else {
    h.points = keys.points;
    if (keys.have_width && keys.width * keys.height != h.points) {
      return Result::failure(fileError(path, "PCD header: POINTS differs from WIDTH x HEIGHT"));
    }
  }
  int ix = -1, iy = -1, iz = -1;
  for (std::size_t i = 0; i < h.fields.size(); ++i) {
    PcdField& f = h.fields[i];
    f.size = keys.sizes[i];
    f.type = keys.types[i];
    f.count = keys.counts[i];
    if (f.type == 'F' && f.size != 4 && f.size != 8) {
      return Result::failure(fileError(path, "PCD field '" + f.name + "': float of size " + std::to_string(f.size)));
    }
    f.offset = h.record_size;
    h.record_size += std::size_t(f.size) * std::size_t(f.count);
    if (f.name == "x") ix = int(i);
    if (f.name == "y") iy = int(i);
    if (f.name == "z") iz = int(i);
  }
  if (ix < 0 || iy < 0 || iz < 0) return Result::failure(fileError(path, "PCD file has no x, y, z fields"));
  h.xyz[0] = std::size_t(ix);
  h.xyz[1] = std::size_t(iy);
  h.xyz[2] = std::size_t(iz);
  return Result::success();
}

/// The header: keyword lines up to and including DATA.
Expected<PcdHeader> parsePcdHeader(const std::string& path, const std::string& bytes) {
  using Result = Expected<PcdHeader>;
  PcdHeaderKeys keys;
  std::size_t pos = 0;
  int line_no = 0;
  while (keys.data.empty()) {
    if (pos >= bytes.size()) return Result::failure(fileError(path, "not a PCD file (no DATA line)"));
    std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) eol = bytes.size();
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    if (line_no > 64) return Result::failure(fileError(path, "not a PCD file (no DATA line in the first 64 lines)"));
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::vector<std::string> vals;
    for (std::string v; ls >> v;) vals.push_back(v);
    if (const Expected<void> st = readPcdHeaderLine(path, key, vals, line_no, keys); !st) {
      return Result::failure(st.error());
    }
  }
  PcdHeader h;
  h.data = keys.data;
  h.body_start = std::min(pos, bytes.size());
  h.header_lines = line_no;
  if (const Expected<void> st = layOutPcdFields(path, std::move(keys), h); !st) return Result::failure(st.error());
  return h;
}

/// DATA ascii: one point a line, its values separated by white space.
Expected<PcdPoints> readPcdAscii(const std::string& path, const PcdHeader& h, const std::string& bytes) {
  using Result = Expected<PcdPoints>;
  const std::size_t remaining = bytes.size() - h.body_start;
  std::size_t values_per_point = 0;
  std::vector<std::size_t> first_value;  // index of each field's first value in a line
  for (const auto& f : h.fields) {
    first_value.push_back(values_per_point);
    values_per_point += std::size_t(f.count);
  }
  // Each point takes at least two bytes ("0\n"): refuse absurd counts before reserving.
  if (h.points > remaining) return Result::failure(fileError(path, "PCD file is shorter than its POINTS"));
  PcdPoints points;
  points.reserve(h.points);
  std::istringstream data(bytes.substr(h.body_start));
  std::string line;
  int data_line = h.header_lines;
  while (points.size() < h.points && std::getline(data, line)) {
    ++data_line;
    std::istringstream ls(line);
    std::vector<std::string> cells;
    for (std::string c; ls >> c;) cells.push_back(c);
    if (cells.empty()) continue;
    if (cells.size() != values_per_point) {
      return Result::failure(fileError(path, "line " + std::to_string(data_line) + ": " + std::to_string(cells.size()) +
                                            " values, expected " + std::to_string(values_per_point)));
    }
    Eigen::Vector3f p;
    for (int k = 0; k < 3; ++k) {
      const std::string& c = cells[first_value[h.xyz[k]]];
      char* end = nullptr;
      const double v = std::strtod(c.c_str(), &end);
      if (end == c.c_str() || *end != '\0') {
        return Result::failure(fileError(path, "line " + std::to_string(data_line) + ": '" + c + "' is not a number"));
      }
      p[k] = float(v);  // nan stays nan: the map drops and counts it
    }
    points.push_back(p);
  }
  if (points.size() != h.points) return Result::failure(fileError(path, "PCD file is shorter than its POINTS"));
  return points;
}

/// DATA binary: packed records, one a point.
Expected<PcdPoints> readPcdBinary(const std::string& path, const PcdHeader& h, const std::string& bytes) {
  const std::size_t remaining = bytes.size() - h.body_start;
  if (h.record_size == 0 || remaining / h.record_size < h.points) {
    return Expected<PcdPoints>::failure(fileError(path, "PCD file is shorter than its POINTS"));
  }
  const unsigned char* data = reinterpret_cast<const unsigned char*>(bytes.data()) + h.body_start;
  const PcdField* xyz[3] = {&h.fields[h.xyz[0]], &h.fields[h.xyz[1]], &h.fields[h.xyz[2]]};
  PcdPoints points;
  points.reserve(h.points);
  for (std::size_t i = 0; i < h.points; ++i) {
    const unsigned char* rec = data + i * h.record_size;
    points.emplace_back(float(readValue(rec + xyz[0]->offset, *xyz[0])), float(readValue(rec + xyz[1]->offset, *xyz[1])),
                        float(readValue(rec + xyz[2]->offset, *xyz[2])));
  }
  return points;
}

/// DATA binary_compressed: u32 compressed size, u32 uncompressed size, LZF
/// data; uncompressed, each field's values are stored contiguously (field
/// after field).
Expected<PcdPoints> readPcdBinaryCompressed(const std::string& path, const PcdHeader& h, const std::string& bytes) {
  using Result = Expected<PcdPoints>;
  const std::size_t remaining = bytes.size() - h.body_start;
  const unsigned char* data = reinterpret_cast<const unsigned char*>(bytes.data()) + h.body_start;
  if (remaining < 8) return Result::failure(fileError(path, "PCD compressed data is truncated"));
  std::uint32_t csize = 0, usize = 0;
  std::memcpy(&csize, data, 4);
  std::memcpy(&usize, data + 4, 4);
  if (csize > remaining - 8) return Result::failure(fileError(path, "PCD compressed data is truncated"));
  if (h.record_size == 0 || usize != h.record_size * h.points) {
    return Result::failure(fileError(path, "PCD compressed data size does not match POINTS x record size"));
  }
  // LZF expands at most ~33x (a 3-byte back reference yields 264 bytes):
  // refuse a header that claims more before allocating it.
  if (std::uint64_t(usize) > 100 * (std::uint64_t(csize) + 1)) {
    return Result::failure(fileError(path, "PCD compressed data is corrupt (impossible compression ratio)"));
  }
  std::vector<unsigned char> raw(usize);
  if (usize > 0 && !lzfDecompress(data + 8, csize, raw.data(), usize)) {
    return Result::failure(fileError(path, "PCD compressed data is corrupt"));
  }
  const PcdField* xyz[3] = {&h.fields[h.xyz[0]], &h.fields[h.xyz[1]], &h.fields[h.xyz[2]]};
  std::size_t field_start[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) field_start[k] = xyz[k]->offset * h.points;  // SoA: offset scales by count
  PcdPoints points;
  points.reserve(h.points);
  for (std::size_t i = 0; i < h.points; ++i) {
    Eigen::Vector3f p;
    for (int k = 0; k < 3; ++k) {
      const std::size_t stride = std::size_t(xyz[k]->size) * std::size_t(xyz[k]->count);
      p[k] = float(readValue(raw.data() + field_start[k] + i * stride, *xyz[k]));
    }
    points.push_back(p);
  }
  return points;
}

}  // namespace

Expected<std::vector<Eigen::Vector3f>> loadPcd(const std::string& path) {
  using Result = Expected<PcdPoints>;
  std::ifstream in(path, std::ios::binary);
  if (!in) return Result::failure(fileError(path, "cannot open PCD file"));
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string bytes = buf.str();
  const Expected<PcdHeader> header = parsePcdHeader(path, bytes);
  if (!header) return Result::failure(header.error());
  if (header->data == "ascii") return readPcdAscii(path, *header, bytes);
  if (header->data == "binary") return readPcdBinary(path, *header, bytes);
  return readPcdBinaryCompressed(path, *header, bytes);
}

Expected<void> savePcd(const std::string& path, const std::vector<Eigen::Vector3f>& points) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Expected<void>::failure(path + ": cannot write PCD file");
    out << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
           "COUNT 1 1 1\nWIDTH "
        << points.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << points.size() << "\nDATA binary\n";
    for (const auto& p : points) out.write(reinterpret_cast<const char*>(p.data()), 3 * sizeof(float));
    if (!out.flush()) return Expected<void>::failure(path + ": cannot write PCD file");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return Expected<void>::failure(path + ": cannot write PCD file");
  return Expected<void>::success();
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string formatFixed(double v, int decimals) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(decimals) << v;
  return os.str();
}

std::string formatPoint(const Eigen::Vector3d& p, int significant) {
  std::ostringstream os;
  os.precision(significant);
  os << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return os.str();
}

std::string formatPointFixed(const Eigen::Vector3d& p, int decimals) {
  return "(" + formatFixed(p.x(), decimals) + ", " + formatFixed(p.y(), decimals) + ", " + formatFixed(p.z(), decimals) +
         ")";
}

Expected<CsvTable> CsvTable::read(const std::string& path) { return fromReader(CsvReader::open(path)); }

Expected<CsvTable> CsvTable::parse(const std::string& text, const std::string& name) {
  return fromReader(CsvReader::fromText(text, name));
}

Expected<CsvTable> CsvTable::fromReader(Expected<CsvReader> reader) {
  using Result = Expected<CsvTable>;
  if (!reader) return Result::failure(reader.error());
  CsvReader& r = reader.value();
  CsvTable t;
  t.name_ = r.name();
  t.index_ = r.columns();
  std::vector<std::string_view> cells;
  while (true) {
    const auto more = r.next(cells);
    if (!more) return Result::failure(more.error());
    if (!more.value()) return t;
    t.cells_.emplace_back(cells.begin(), cells.end());
    t.lines_.push_back(r.line());
  }
}

const std::string& CsvTable::text(std::size_t r, const std::string& column) const {
  return cells_.at(r).at(index_.at(column));
}

namespace {

/// A cell as a finite number (CsvTable::number, CsvReader::number);
/// `where()` starts the messages.
template <class Where>
Expected<double> parseCsvNumber(const std::string& s, const Where& where) {
  if (s.empty()) return Expected<double>::failure(where() + "empty cell");
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE) {
    return Expected<double>::failure(where() + "'" + s + "' is not a number");
  }
  if (!std::isfinite(v)) return Expected<double>::failure(where() + "'" + s + "' is not finite");
  return v;
}

std::string_view trimView(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

/// The trimmed cells of a trimmed line: n commas give n + 1 cells (CsvTable's split).
void splitView(std::string_view line, std::vector<std::string_view>& cells) {
  cells.clear();
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      cells.push_back(trimView(line.substr(start)));
      return;
    }
    cells.push_back(trimView(line.substr(start, comma - start)));
    start = comma + 1;
  }
}

}  // namespace

Expected<double> CsvTable::number(std::size_t r, const std::string& column) const {
  return parseCsvNumber(text(r, column),
                        [&] { return name_ + ":" + std::to_string(lines_[r]) + ": column '" + column + "': "; });
}

Expected<CsvReader> CsvReader::open(const std::string& path) {
  CsvReader r;
  r.name_ = path;
  r.buffer_.reset(new char[1 << 20]);
  auto in = std::make_unique<std::ifstream>();
  in->rdbuf()->pubsetbuf(r.buffer_.get(), 1 << 20);
  in->open(path);
  if (!*in) return Expected<CsvReader>::failure(path + ": cannot open file");
  r.in_ = std::move(in);
  return withHeader(std::move(r));
}

Expected<CsvReader> CsvReader::fromText(const std::string& text, const std::string& name) {
  CsvReader r;
  r.name_ = name;
  r.in_ = std::make_unique<std::istringstream>(text);
  return withHeader(std::move(r));
}

Expected<CsvReader> CsvReader::withHeader(CsvReader r) {
  using Result = Expected<CsvReader>;
  const std::string& path = r.name_;
  std::vector<std::string_view> cells;
  while (std::getline(*r.in_, r.text_)) {
    ++r.line_;
    const std::string_view stripped = trimView(r.text_);
    if (stripped.empty() || stripped[0] == '#') continue;
    splitView(stripped, cells);
    for (std::size_t i = 0; i < cells.size(); ++i) {
      const std::string cell(cells[i]);
      if (cell.empty()) return Result::failure(path + ":" + std::to_string(r.line_) + ": empty column name");
      if (!r.index_.emplace(cell, i).second) {
        return Result::failure(path + ":" + std::to_string(r.line_) + ": duplicated column '" + cell + "'");
      }
    }
    r.width_ = cells.size();
    return r;
  }
  if (r.in_->bad()) return Result::failure(path + ": cannot read file");
  return Result::failure(path + ": empty file (no header row)");
}

long CsvReader::column(const std::string& name) const {
  const auto it = index_.find(name);
  return it == index_.end() ? -1 : long(it->second);
}

namespace {

/// "<name>: missing column(s): c, d" for the columns `index` lacks.
Expected<void> requireColumnsIn(const std::string& name, const std::map<std::string, std::size_t>& index,
                                const std::vector<std::string>& columns) {
  std::string missing;
  for (const auto& c : columns) {
    if (!index.count(c)) missing += (missing.empty() ? "" : ", ") + c;
  }
  if (!missing.empty()) return Expected<void>::failure(name + ": missing column(s): " + missing);
  return Expected<void>::success();
}

}  // namespace

Expected<void> CsvReader::requireColumns(const std::vector<std::string>& columns) const {
  return requireColumnsIn(name_, index_, columns);
}

Expected<void> CsvTable::requireColumns(const std::vector<std::string>& columns) const {
  return requireColumnsIn(name_, index_, columns);
}

Expected<bool> CsvReader::next(std::vector<std::string_view>& cells) {
  while (std::getline(*in_, text_)) {
    ++line_;
    const std::string_view stripped = trimView(text_);
    if (stripped.empty() || stripped[0] == '#') continue;
    splitView(stripped, cells);
    if (cells.size() != width_) {
      return Expected<bool>::failure(name_ + ":" + std::to_string(line_) + ": " + std::to_string(cells.size()) +
                                     " cells, the header has " + std::to_string(width_));
    }
    return true;
  }
  if (in_->bad()) return Expected<bool>::failure(name_ + ": cannot read file");
  return false;
}

Expected<double> CsvReader::number(std::string_view cell, const std::string& column) const {
  return parseCsvNumber(std::string(cell),
                        [&] { return name_ + ":" + std::to_string(line_) + ": column '" + column + "': "; });
}

std::string parentDirectory(const std::string& path) {
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

std::string joinPath(const std::string& directory, const std::string& relative) {
  if (!relative.empty() && relative[0] == '/') return relative;
  if (directory.empty() || directory == ".") return relative;
  return directory + "/" + relative;
}

Expected<void> writeFileAtomically(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Expected<void>::failure(path + ": cannot write");
    out.write(bytes.data(), std::streamsize(bytes.size()));
    out.flush();
    if (!out) {
      out.close();
      std::remove(tmp.c_str());
      return Expected<void>::failure(path + ": cannot write");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return Expected<void>::failure(path + ": cannot replace");
  }
  return Expected<void>::success();
}

}  // namespace propeml
