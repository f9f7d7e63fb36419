// C3D importer, written from the public format description (c3d.org): header block, parameter
// section, 3-D points, analog channels, FORCE_PLATFORM types 1-4, EVENT and SUBJECT groups.
// Intel, DEC (VAX floats) and MIPS/SGI (big-endian) files are read. The file is read into memory
// once; every read from the buffer is bounds-checked, and bad input throws InputError naming the
// file and what is wrong.
#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/io/io.h"
#include "core/text_util.h"

namespace kneesim {
namespace {

constexpr size_t kBlockBytes = 512;
constexpr double kCopMinForce_N = 10.0;      // COP is NaN below this normal force
constexpr double kLoadedBaseline_N = 50.0;   // a FORCE_PLATFORM:ZERO window this loaded is not a baseline
constexpr size_t kMaxFileBytes = size_t{1} << 32;  // 4 GiB: anything larger is refused

enum class Processor { kIntel, kDec, kMips };

// 16-bit word at p in the file's byte order (DEC and Intel little-endian, MIPS big-endian).
inline uint16_t DecodeU16(const uint8_t* p, Processor proc) {
  return proc == Processor::kMips ? static_cast<uint16_t>(p[0] << 8 | p[1]) : static_cast<uint16_t>(p[1] << 8 | p[0]);
}

// 32-bit float at p: IEEE little-endian (Intel), IEEE big-endian (MIPS) or VAX F_floating (DEC).
inline float DecodeF32(const uint8_t* p, Processor proc) {
  uint32_t u = 0;
  switch (proc) {
    case Processor::kIntel: u = uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24; break;
    case Processor::kMips: u = uint32_t{p[3]} | uint32_t{p[2]} << 8 | uint32_t{p[1]} << 16 | uint32_t{p[0]} << 24; break;
    case Processor::kDec: {
      // VAX F: two little-endian 16-bit words, the high word (sign, exponent) first; exponent bias
      // 128 with a 0.1f mantissa, so the same bits read as IEEE are 4 times the value.
      u = uint32_t{p[2]} | uint32_t{p[3]} << 8 | uint32_t{p[0]} << 16 | uint32_t{p[1]} << 24;
      if ((u & 0x7f800000u) == 0) return (u & 0x80000000u) ? std::numeric_limits<float>::quiet_NaN() : 0.0f;
      float f;
      std::memcpy(&f, &u, 4);
      return static_cast<float>(0.25 * f);
    }
  }
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// The whole file in memory with bounds-checked reads in the file's number format.
class Buffer {
 public:
  explicit Buffer(const std::string& path) : path_(path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) Fail("cannot open file");
    const std::streamoff n = in.tellg();
    if (n < 0) Fail("cannot determine the file size");
    if (static_cast<uint64_t>(n) > kMaxFileBytes) Fail("file is " + std::to_string(n) + " bytes; larger than 4 GiB is refused");
    bytes_.resize(static_cast<size_t>(n));
    in.seekg(0);
    if (n > 0 && !in.read(reinterpret_cast<char*>(bytes_.data()), n)) Fail("cannot read the file");
  }

  [[noreturn]] void Fail(const std::string& message) const { throw InputError(path_, message); }
  size_t size() const { return bytes_.size(); }
  size_t NumBlocks() const { return (bytes_.size() + kBlockBytes - 1) / kBlockBytes; }
  void set_processor(Processor p) { proc_ = p; }
  Processor processor() const { return proc_; }

  // Throws unless bytes [at, at + n) are inside the file.
  void Require(size_t at, size_t n) const {
    if (at > size() || n > size() - at)
      Fail("unexpected end of file: needs bytes " + std::to_string(at) + ".." + std::to_string(at + n) +
           ", the file has " + std::to_string(size()) + " (truncated?)");
  }
  const uint8_t* At(size_t at, size_t n) const {
    Require(at, n);
    return bytes_.data() + at;
  }
  uint8_t U8(size_t at) const { return *At(at, 1); }
  int8_t I8(size_t at) const { return static_cast<int8_t>(U8(at)); }
  uint16_t U16(size_t at) const { return DecodeU16(At(at, 2), proc_); }
  int16_t I16(size_t at) const { return static_cast<int16_t>(U16(at)); }
  float F32(size_t at) const { return DecodeF32(At(at, 4), proc_); }

 private:
  std::string path_;
  std::vector<uint8_t> bytes_;
  Processor proc_ = Processor::kIntel;
};

// One parameter as stored: element type, dimensions (first varies fastest) and decoded values.
struct Param {
  int type = 0;                 // -1 char, 1 byte, 2 int16, 4 float
  std::vector<int> dims;
  std::vector<double> numbers;  // types 1, 2, 4
  std::string text;             // type -1
};

// v as an integer, or fallback when v is not finite or beyond +-1e15.
long SafeLong(double v, long fallback) {
  return std::abs(v) < 1e15 ? static_cast<long>(std::lround(v)) : fallback;
}

std::string Upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::string TrimRight(std::string s) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  return s;
}

// All parameters by "GROUP:NAME" (upper case) with typed accessors.
class Params {
 public:
  void Add(const std::string& key, Param p) { table_.emplace(key, std::move(p)); }
  const Param* Find(const std::string& group, const std::string& name) const {
    auto it = table_.find(group + ":" + name);
    return it == table_.end() ? nullptr : &it->second;
  }
  // First element as a number, or fallback when absent or not numeric.
  double Number(const std::string& group, const std::string& name, double fallback) const {
    const Param* p = Find(group, name);
    return p && !p->numbers.empty() ? p->numbers.front() : fallback;
  }
  // A count: int16 values above 32767 are stored negative and read back as unsigned.
  long Count(const std::string& group, const std::string& name, long fallback) const {
    const Param* p = Find(group, name);
    if (!p || p->numbers.empty()) return fallback;
    const double v = p->numbers.front();
    if (p->type == 2 && v < 0) return static_cast<long>(v) + 65536;
    return SafeLong(v, fallback);
  }
  // All numbers of NAME followed by NAME2, NAME3, ... (continuations beyond 255 entries).
  std::vector<double> Numbers(const std::string& group, const std::string& name) const {
    std::vector<double> out;
    for (int k = 1;; ++k) {
      const Param* p = Find(group, k == 1 ? name : name + std::to_string(k));
      if (!p) break;
      out.insert(out.end(), p->numbers.begin(), p->numbers.end());
    }
    return out;
  }
  // All strings of NAME, NAME2, ...; each trimmed of trailing spaces.
  std::vector<std::string> Strings(const std::string& group, const std::string& name) const {
    std::vector<std::string> out;
    for (int k = 1;; ++k) {
      const Param* p = Find(group, k == 1 ? name : name + std::to_string(k));
      if (!p || p->type != -1) break;
      if (p->dims.empty()) {
        out.push_back(TrimRight(p->text));
        continue;
      }
      const size_t len = static_cast<size_t>(p->dims[0]);
      if (len == 0) continue;
      for (size_t at = 0; at + len <= p->text.size(); at += len) out.push_back(TrimRight(p->text.substr(at, len)));
    }
    return out;
  }
  std::string String(const std::string& group, const std::string& name) const {
    auto s = Strings(group, name);
    return s.empty() ? std::string() : s.front();
  }

 private:
  std::map<std::string, Param> table_;
};

// Reads the group and parameter records of the parameter section [begin, end) of the buffer.
Params ParseParameters(const Buffer& buf, size_t begin, size_t end) {
  std::map<int, std::string> group_names;
  std::vector<std::pair<int, std::pair<std::string, Param>>> pending;  // group id, (name, param)
  auto fail_at = [&](size_t pos, const std::string& what) {
    buf.Fail("parameter section: record at byte " + std::to_string(pos) + " " + what);
  };
  size_t pos = begin + 4;
  while (pos + 2 <= end) {
    const int name_len = std::abs(static_cast<int>(buf.I8(pos)));
    const int id = buf.I8(pos + 1);
    if (name_len == 0 || id == 0) break;  // end of the records
    const size_t name_at = pos + 2, offset_at = name_at + name_len, body = offset_at + 2;
    if (body > end) fail_at(pos, "runs past the end of the parameter section");
    const std::string name = Upper(std::string(reinterpret_cast<const char*>(buf.At(name_at, name_len)), name_len));
    const int next = buf.I16(offset_at);
    if (id < 0) {
      group_names.emplace(-id, name);
    } else {
      Param p;
      if (body + 2 > end) fail_at(pos, "(" + name + ") runs past the end of the parameter section");
      p.type = buf.I8(body);
      const int num_dims = buf.U8(body + 1);
      if (p.type != -1 && p.type != 1 && p.type != 2 && p.type != 4)
        fail_at(pos, "(" + name + ") has element type " + std::to_string(p.type) + " (allowed: -1, 1, 2, 4)");
      if (num_dims > 7) fail_at(pos, "(" + name + ") has " + std::to_string(num_dims) + " dimensions (at most 7)");
      const size_t data_at = body + 2 + num_dims;
      if (data_at > end) fail_at(pos, "(" + name + ") runs past the end of the parameter section");
      uint64_t count = 1;  // at most 255^7, no overflow
      for (int d = 0; d < num_dims; ++d) {
        p.dims.push_back(buf.U8(body + 2 + d));
        count *= static_cast<uint64_t>(p.dims.back());
      }
      const uint64_t bytes = count * static_cast<uint64_t>(std::abs(p.type));
      if (bytes > end - data_at)
        fail_at(pos, "(" + name + ") holds " + std::to_string(bytes) + " bytes of data, beyond the end of the parameter section");
      if (p.type == -1) {
        p.text.assign(reinterpret_cast<const char*>(buf.At(data_at, bytes)), bytes);
      } else {
        p.numbers.resize(count);
        for (uint64_t i = 0; i < count; ++i) {
          const size_t at = data_at + i * std::abs(p.type);
          p.numbers[i] = p.type == 1 ? buf.U8(at) : p.type == 2 ? buf.I16(at) : buf.F32(at);
        }
      }
      pending.push_back({id, {name, std::move(p)}});
    }
    if (next == 0) break;  // last record
    if (next < 2) fail_at(pos, "(" + name + ") points backwards (offset " + std::to_string(next) + ")");
    pos = offset_at + static_cast<size_t>(next);
  }
  Params params;
  for (auto& [id, np] : pending) {
    auto g = group_names.find(id);
    if (g != group_names.end()) params.Add(g->second + ":" + np.first, std::move(np.second));
  }
  return params;
}

// Metres per unit of a length unit string, or 0 when unknown.
double MetresPerUnit(const std::string& units) {
  const std::string u = ToLower(units);
  if (u == "mm") return 1e-3;
  if (u == "cm") return 1e-2;
  if (u == "m") return 1.0;
  return 0.0;
}

// Newton-metres per unit of a moment unit string ("Nmm", "N.m", ...), or 0 when unknown.
double NewtonMetresPerUnit(const std::string& units) {
  std::string u;
  for (char c : ToLower(units))
    if (std::isalpha(static_cast<unsigned char>(c))) u += c;
  if (u == "nmm") return 1e-3;
  if (u == "ncm") return 1e-2;
  if (u == "nm") return 1.0;
  return 0.0;
}

// Layout of the 3-D and analog data section, from the header and the parameters.
struct Layout {
  size_t data_at = 0;         // byte offset of the first frame
  bool is_float = false;      // POINT:SCALE < 0
  double point_scale = 1.0;   // |POINT:SCALE|: POINT units per int16 step
  size_t word_bytes = 2;      // 2 (int) or 4 (float)
  long num_points = 0;
  long num_frames = 0;
  long first_frame = 1;       // header word 4, 1-based
  double rate_hz = 0;
  long num_channels = 0;      // ANALOG:USED
  long samples_per_frame = 0; // analog samples per point frame
  size_t frame_bytes = 0;
};

// Reads the parameter header, the processor type and the parameters.
Params ReadParameterSection(Buffer& buf) {
  if (buf.size() < kBlockBytes)
    buf.Fail("file is " + std::to_string(buf.size()) + " bytes, shorter than the 512-byte C3D header");
  if (buf.U8(1) != 0x50) {
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02X", buf.U8(1));
    buf.Fail(std::string("byte 2 is ") + hex + ", not 0x50: not a C3D file");
  }
  const int param_block = buf.U8(0);
  if (param_block < 2) buf.Fail("header points to parameter block " + std::to_string(param_block) + " (must be >= 2)");
  const size_t begin = (param_block - 1) * kBlockBytes;
  if (begin + 4 > buf.size())
    buf.Fail("parameter section at block " + std::to_string(param_block) + " is beyond the end of the file (" +
             std::to_string(buf.NumBlocks()) + " blocks)");
  const int processor = buf.U8(begin + 3);
  switch (processor) {
    case 84: buf.set_processor(Processor::kIntel); break;
    case 85: buf.set_processor(Processor::kDec); break;
    case 86: buf.set_processor(Processor::kMips); break;
    default:
      buf.Fail("unsupported processor type " + std::to_string(processor) +
               " in the parameter header (supported: 84 Intel, 85 DEC, 86 MIPS/SGI)");
  }
  const int num_blocks = buf.U8(begin + 2);
  const size_t end = std::min(buf.size(), begin + std::max(num_blocks, 1) * kBlockBytes);
  return ParseParameters(buf, begin, end);
}

// Data layout from the header and POINT/ANALOG parameters; checks the data fit in the file.
Layout ReadLayout(const Buffer& buf, const Params& prm, std::vector<std::string>& warnings) {
  Layout L;
  const long header_points = buf.U16(2);
  const long header_analog_words = buf.U16(4);
  L.first_frame = buf.U16(6);
  const long header_last = buf.U16(8);
  const double header_scale = buf.F32(12);
  const long header_data_block = buf.U16(16);
  const long header_spf = buf.U16(18);
  const double header_rate = buf.F32(20);

  L.num_points = prm.Count("POINT", "USED", header_points);
  if (L.num_points != header_points)
    warnings.push_back("C3D header says " + std::to_string(header_points) + " points, POINT:USED " +
                       std::to_string(L.num_points) + "; POINT:USED is used");
  const double scale = prm.Number("POINT", "SCALE", header_scale);
  if (!std::isfinite(scale) || (scale == 0 && L.num_points > 0))
    buf.Fail("POINT:SCALE is " + std::to_string(scale) + " (must be non-zero: < 0 float data, > 0 integer data)");
  L.is_float = scale < 0;
  L.point_scale = std::abs(scale);
  L.word_bytes = L.is_float ? 4 : 2;
  L.rate_hz = prm.Number("POINT", "RATE", header_rate);
  if (!(L.rate_hz > 0) || !std::isfinite(L.rate_hz) || L.rate_hz > 1e6)
    buf.Fail("POINT:RATE is " + std::to_string(L.rate_hz) + " Hz (must be in (0, 1e6])");

  // Frames: header first/last (16-bit), unless TRIAL:ACTUAL_*_FIELD (32-bit as two words) or a
  // float POINT:FRAMES say there are more than 65535.
  long frames = header_last >= L.first_frame ? header_last - L.first_frame + 1 : -1;
  const Param* t0 = prm.Find("TRIAL", "ACTUAL_START_FIELD");
  const Param* t1 = prm.Find("TRIAL", "ACTUAL_END_FIELD");
  if (t0 && t1 && t0->numbers.size() >= 2 && t1->numbers.size() >= 2 && t0->type == 2 && t1->type == 2) {
    auto word = [](double v) { return static_cast<long>(v < 0 ? v + 65536 : v); };
    const long first = word(t0->numbers[0]) + 65536 * word(t0->numbers[1]);
    const long last = word(t1->numbers[0]) + 65536 * word(t1->numbers[1]);
    if (last >= first && last - first + 1 > 65535) {
      frames = last - first + 1;
      L.first_frame = first;
    }
  }
  const long param_frames = prm.Count("POINT", "FRAMES", -1);
  if (frames < 0 || (param_frames > 65535 && param_frames > frames)) frames = param_frames;
  if (frames < 0) buf.Fail("no valid frame count (header frames " + std::to_string(L.first_frame) + ".." +
                           std::to_string(header_last) + ", no POINT:FRAMES)");
  if (frames > 100000000) buf.Fail("frame count " + std::to_string(frames) + " is absurd (at most 1e8)");
  if (param_frames >= 0 && param_frames != frames)
    warnings.push_back("POINT:FRAMES is " + std::to_string(param_frames) + ", the header gives " +
                       std::to_string(frames) + " frames; the header is used");
  L.num_frames = frames;

  // Analog channels interleaved after the points of each frame.
  L.num_channels = prm.Count("ANALOG", "USED", -1);
  const double analog_rate = prm.Number("ANALOG", "RATE", 0.0);
  if (L.num_channels < 0) {  // no ANALOG group: the header alone
    L.samples_per_frame = std::max(header_spf, 1L);
    L.num_channels = header_analog_words / L.samples_per_frame;
  } else if (analog_rate > 0 && std::isfinite(analog_rate)) {
    const double ratio = analog_rate / L.rate_hz;
    L.samples_per_frame = SafeLong(ratio, -1);
    if (L.num_channels > 0 && L.samples_per_frame > 0 && std::abs(ratio - L.samples_per_frame) > 1e-3)
      warnings.push_back("ANALOG:RATE " + std::to_string(analog_rate) + " Hz is not a multiple of POINT:RATE " +
                         std::to_string(L.rate_hz) + " Hz");
  } else {
    L.samples_per_frame = header_spf;
  }
  if (L.num_channels > 0 && (L.samples_per_frame < 1 || L.samples_per_frame > 100000))
    buf.Fail("ANALOG:RATE gives " + std::to_string(L.samples_per_frame) +
             " analog samples per point frame (must be 1..100000)");
  if (L.num_channels == 0) L.samples_per_frame = 1;
  if (L.num_channels * L.samples_per_frame != header_analog_words)
    warnings.push_back("C3D header says " + std::to_string(header_analog_words) + " analog words per frame, ANALOG:USED x "
                       "samples per frame give " + std::to_string(L.num_channels * L.samples_per_frame) +
                       "; the parameters are used");

  const long data_block = prm.Count("POINT", "DATA_START", header_data_block);
  if (data_block < 2) buf.Fail("POINT:DATA_START is block " + std::to_string(data_block) + " (must be >= 2)");
  L.data_at = static_cast<size_t>(data_block - 1) * kBlockBytes;
  L.frame_bytes = (4 * static_cast<size_t>(L.num_points) + static_cast<size_t>(L.num_channels * L.samples_per_frame)) *
                  L.word_bytes;
  const uint64_t need = static_cast<uint64_t>(L.frame_bytes) * static_cast<uint64_t>(L.num_frames);
  if (L.data_at > buf.size() || need > buf.size() - L.data_at)
    buf.Fail("data section at block " + std::to_string(data_block) + " needs " + std::to_string(need) + " bytes for " +
             std::to_string(L.num_frames) + " frames, the file has " +
             std::to_string(L.data_at > buf.size() ? 0 : buf.size() - L.data_at) + " bytes from there (truncated?)");
  return L;
}

// 3-D points in metres, NaN where missing.
MarkerData ReadMarkers(const Buffer& buf, const Params& prm, const Layout& L, double m_per_unit,
                       std::vector<std::string>& warnings) {
  MarkerData md;
  md.rate_hz = L.rate_hz;
  md.first_time_s = (L.first_frame - 1) / L.rate_hz;
  md.num_frames = static_cast<int>(L.num_frames);
  md.labels = prm.Strings("POINT", "LABELS");
  if (static_cast<long>(md.labels.size()) < L.num_points) {
    warnings.push_back("POINT:LABELS names " + std::to_string(md.labels.size()) + " of " +
                       std::to_string(L.num_points) + " points; the others are named M001, M002, ...");
    for (long i = static_cast<long>(md.labels.size()); i < L.num_points; ++i) {
      std::string number = std::to_string(i + 1);
      md.labels.push_back("M" + std::string(number.size() < 3 ? 3 - number.size() : 0, '0') + number);
    }
  }
  md.labels.resize(L.num_points);
  const size_t np = static_cast<size_t>(L.num_points);
  md.xyz_m.resize(np * L.num_frames);
  const Processor proc = buf.processor();
  const uint8_t* data = buf.At(L.data_at, L.frame_bytes * L.num_frames);
  const double int_scale_m = L.point_scale * m_per_unit;
  const Eigen::Vector3d missing = Eigen::Vector3d::Constant(kNaN);
  for (long f = 0; f < L.num_frames; ++f) {
    const uint8_t* p = data + f * L.frame_bytes;
    Eigen::Vector3d* out = md.xyz_m.data() + f * np;
    for (size_t m = 0; m < np; ++m, p += 4 * L.word_bytes) {
      double x, y, z, residual;
      if (L.is_float) {
        x = DecodeF32(p, proc), y = DecodeF32(p + 4, proc), z = DecodeF32(p + 8, proc);
        residual = DecodeF32(p + 12, proc);
        x *= m_per_unit, y *= m_per_unit, z *= m_per_unit;
      } else {
        x = static_cast<int16_t>(DecodeU16(p, proc)) * int_scale_m;
        y = static_cast<int16_t>(DecodeU16(p + 2, proc)) * int_scale_m;
        z = static_cast<int16_t>(DecodeU16(p + 4, proc)) * int_scale_m;
        residual = static_cast<int16_t>(DecodeU16(p + 6, proc));
      }
      // Missing: a negative residual word, or all-zero coordinates (how some writers mark gaps).
      const bool invalid = residual < 0 || (x == 0 && y == 0 && z == 0) || !std::isfinite(x + y + z);
      out[m] = invalid ? missing : Eigen::Vector3d(x, y, z);
    }
  }
  return md;
}

// Scaled values of some analog channels, read straight from the data section:
// (raw - ANALOG:OFFSET) * ANALOG:SCALE * ANALOG:GEN_SCALE - baseline.
class AnalogChannels {
 public:
  AnalogChannels(const Buffer& buf, const Params& prm, const Layout& L, std::vector<int> channels)
      : L_(L), proc_(buf.processor()), channels_(std::move(channels)) {
    const std::vector<double> scale = prm.Numbers("ANALOG", "SCALE");
    const std::vector<double> offset = prm.Numbers("ANALOG", "OFFSET");
    const double gen_scale = prm.Number("ANALOG", "GEN_SCALE", 1.0);
    unsigned_ = Upper(prm.String("ANALOG", "FORMAT")) == "UNSIGNED";
    for (int c : channels_) {
      double zero = static_cast<size_t>(c) < offset.size() ? offset[c] : 0.0;
      if (unsigned_ && zero < 0) zero += 65536;  // offsets of unsigned data are unsigned words
      zero_.push_back(zero);
      gain_.push_back((static_cast<size_t>(c) < scale.size() ? scale[c] : 1.0) * gen_scale);
    }
    base_.assign(channels_.size(), 0.0);
    data_ = buf.At(L.data_at, L.frame_bytes * L.num_frames) + 4 * static_cast<size_t>(L.num_points) * L.word_bytes;
    sample_bytes_ = static_cast<size_t>(L.num_channels) * L.word_bytes;
  }

  size_t NumSamples() const { return static_cast<size_t>(L_.num_frames * L_.samples_per_frame); }
  int NumChannels() const { return static_cast<int>(channels_.size()); }
  void SetBaseline(int k, double value) { base_[k] = value; }

  // Calls visit(s, value) for samples s in [s0, s1), value(k) giving channel k of sample s.
  template <typename Visit>
  void ForEachSample(size_t s0, size_t s1, Visit&& visit) const {
    const size_t spf = static_cast<size_t>(L_.samples_per_frame);
    size_t s = s0;
    while (s < s1) {
      size_t j = s % spf;
      const uint8_t* p = data_ + (s / spf) * L_.frame_bytes + j * sample_bytes_;
      for (; j < spf && s < s1; ++j, ++s, p += sample_bytes_) visit(s, [this, p](int k) { return Value(p, k); });
    }
  }

 private:
  double Value(const uint8_t* sample, int k) const {
    const uint8_t* p = sample + channels_[k] * L_.word_bytes;
    const double raw = L_.is_float ? DecodeF32(p, proc_)
                       : unsigned_ ? DecodeU16(p, proc_)
                                   : static_cast<int16_t>(DecodeU16(p, proc_));
    return (raw - zero_[k]) * gain_[k] - base_[k];
  }

  const Layout& L_;
  Processor proc_;
  std::vector<int> channels_;             // 0-based analog channel numbers
  std::vector<double> zero_, gain_, base_;
  bool unsigned_ = false;
  const uint8_t* data_ = nullptr;         // first analog word of frame 0
  size_t sample_bytes_ = 0;               // one analog sample of all channels
};

// How one plate turns its channels into force and centre of pressure, and where it lies.
struct PlateModel {
  int type = 2;                                                // FORCE_PLATFORM:TYPE, 1..4
  Eigen::Matrix<double, 6, 6> cal = Eigen::Matrix<double, 6, 6>::Identity();  // type 4
  double a_m = 0, b_m = 0;                                     // type 3 half sensor spacings
  double moment_Nm_per_unit = 1e-3;                            // moment channels (types 2, 4)
  double cop_m_per_unit = 1e-3;                                // COP channels (type 1)
  Eigen::Matrix3d R_lab_plate = Eigen::Matrix3d::Identity();  // columns: plate x, y, z in the lab
  Eigen::Vector3d centre_lab_m = Eigen::Vector3d::Zero();      // centre of the working surface
  Eigen::Vector3d origin_plate_m = Eigen::Vector3d::Zero();    // surface centre seen from the plate origin, plate frame
  std::array<Eigen::Vector3d, 4> corners_lab_m{};
  bool has_corners = false;

  // Force (N) in the plate frame from the channels v(k) of one sample; sets the COP on the
  // surface (m, plate frame, from the plate origin) when the normal force is large enough.
  template <typename V>
  Eigen::Vector3d Force(const V& v, Eigen::Vector3d* cop_plate_m, bool* has_cop) const {
    Eigen::Vector3d F, M;
    const Eigen::Vector3d& o = origin_plate_m;
    switch (type) {
      case 1:  // Fx Fy Fz, COP x y (plate frame), Tz
        F << v(0), v(1), v(2);
        *has_cop = std::abs(F.z()) >= kCopMinForce_N;
        if (*has_cop) *cop_plate_m << v(3) * cop_m_per_unit, v(4) * cop_m_per_unit, o.z();
        return F;
      case 3: {  // Kistler: Fx12 Fx34 Fy14 Fy23 Fz1 Fz2 Fz3 Fz4; sensor i at (+-a, +-b) in quadrant i
        const double fz1 = v(4), fz2 = v(5), fz3 = v(6), fz4 = v(7);
        F << v(0) + v(1), v(2) + v(3), fz1 + fz2 + fz3 + fz4;
        M << b_m * (fz1 + fz2 - fz3 - fz4), a_m * (-fz1 + fz2 + fz3 - fz4), 0.0;
        break;
      }
      case 4: {  // Fx Fy Fz Mx My Mz after the calibration matrix
        Eigen::Matrix<double, 6, 1> w;
        for (int k = 0; k < 6; ++k) w[k] = v(k);
        w = cal * w;
        F = w.head<3>();
        M = w.tail<3>() * moment_Nm_per_unit;
        break;
      }
      default:  // 2: Fx Fy Fz Mx My Mz about the plate origin
        F << v(0), v(1), v(2);
        M << v(3) * moment_Nm_per_unit, v(4) * moment_Nm_per_unit, 0.0;
    }
    *has_cop = std::abs(F.z()) >= kCopMinForce_N;
    // The point P on the surface plane z = o.z whose moment P x F equals M (up to a free moment about z).
    if (*has_cop) *cop_plate_m << (o.z() * F.x() - M.y()) / F.z(), (M.x() + o.z() * F.y()) / F.z(), o.z();
    return F;
  }
};

// Ground reaction force on the body and COP of every sample of one plate, lab frame.
ForcePlate ComputePlate(const PlateModel& model, const AnalogChannels& ch) {
  const size_t n = ch.NumSamples();
  ForcePlate plate;
  plate.force_N.resize(n);
  plate.cop_m.resize(n);
  plate.corners_m = model.corners_lab_m;
  plate.has_corners = model.has_corners;
  const Eigen::Matrix3d& R = model.R_lab_plate;
  const Eigen::Vector3d origin_lab_m = model.centre_lab_m - R * model.origin_plate_m;
  const Eigen::Vector3d no_cop = Eigen::Vector3d::Constant(kNaN);
  double load_sum_N = 0;  // sum of the plate-frame normal force while loaded
  ch.ForEachSample(0, n, [&](size_t i, const auto& v) {
    Eigen::Vector3d cop;
    bool has_cop = false;
    const Eigen::Vector3d F = model.Force(v, &cop, &has_cop);
    plate.force_N[i] = R * F;
    plate.cop_m[i] = has_cop ? Eigen::Vector3d(origin_lab_m + R * cop) : no_cop;
    if (has_cop) load_sum_N += F.z();
  });
  // The plate's z axis points into the plate, so the force on the body has a negative plate z.
  // Writers differ on whether the channels hold the force on the plate or on the body; the data
  // decide (the COP is the same either way).
  if (load_sum_N > 0)
    for (Eigen::Vector3d& f : plate.force_N) f = -f;
  return plate;
}

// Plate model from FORCE_PLATFORM:CORNERS, ORIGIN and CAL_MATRIX of plate k (0-based).
PlateModel MakePlateModel(const Buffer& buf, const Params& prm, int type, long k, double m_per_unit,
                          const std::string& plate_name, std::vector<std::string>& warnings) {
  PlateModel pm;
  pm.type = type;
  const std::vector<double> corners = prm.Numbers("FORCE_PLATFORM", "CORNERS");
  const std::vector<double> origins = prm.Numbers("FORCE_PLATFORM", "ORIGIN");
  Eigen::Vector3d o = Eigen::Vector3d::Zero();
  if (origins.size() >= static_cast<size_t>(3 * (k + 1))) o << origins[3 * k], origins[3 * k + 1], origins[3 * k + 2];
  o *= m_per_unit;
  if (type == 3) {  // ORIGIN = (a, b, az0): half sensor spacings, surface above the sensor plane
    pm.a_m = std::abs(o.x()), pm.b_m = std::abs(o.y());
    o = Eigen::Vector3d(0, 0, -std::abs(o.z()));
  } else if (o.z() > 0) {
    // ORIGIN points from the plate origin to the surface centre, so z < 0 (plate z is down);
    // a positive z is the older centre-to-origin convention: flip it.
    o = -o;
  }
  pm.origin_plate_m = o;
  if (corners.size() >= static_cast<size_t>(12 * (k + 1))) {
    for (int c = 0; c < 4; ++c)
      pm.corners_lab_m[c] =
          Eigen::Vector3d(corners[12 * k + 3 * c], corners[12 * k + 3 * c + 1], corners[12 * k + 3 * c + 2]) * m_per_unit;
    const auto& q = pm.corners_lab_m;  // corner i lies in quadrant i of the plate's x-y plane
    Eigen::Vector3d x = (q[0] - q[1]) + (q[3] - q[2]);
    const Eigen::Vector3d y = (q[0] - q[3]) + (q[1] - q[2]);
    Eigen::Vector3d z = x.cross(y);
    if (!(x.norm() > 0 && z.norm() > 1e-6 * x.squaredNorm()) || !z.allFinite())
      buf.Fail("FORCE_PLATFORM:CORNERS of " + plate_name + " do not span a plane");
    x.normalize();
    z.normalize();
    pm.R_lab_plate.col(0) = x;
    pm.R_lab_plate.col(1) = z.cross(x);
    pm.R_lab_plate.col(2) = z;
    pm.centre_lab_m = (q[0] + q[1] + q[2] + q[3]) / 4.0;
    pm.has_corners = true;
  } else {
    warnings.push_back("FORCE_PLATFORM:CORNERS missing for " + plate_name + "; its forces are in the plate frame");
    pm.corners_lab_m.fill(Eigen::Vector3d::Constant(kNaN));
  }
  return pm;
}

// FORCE_PLATFORM group: every plate's ground reaction force and COP at the analog rate.
ForcePlateData ReadForcePlates(const Buffer& buf, const Params& prm, const Layout& L, double m_per_unit,
                               std::vector<std::string>& warnings) {
  const long num_plates = prm.Count("FORCE_PLATFORM", "USED", 0);
  ForcePlateData fp;
  fp.rate_hz = L.rate_hz * L.samples_per_frame;
  fp.first_time_s = (L.first_frame - 1) / L.rate_hz;
  fp.num_samples = static_cast<int>(L.num_frames * L.samples_per_frame);
  if (num_plates <= 0) return fp;
  if (num_plates > 1000) buf.Fail("FORCE_PLATFORM:USED is " + std::to_string(num_plates) + " (at most 1000)");
  if (L.num_channels <= 0)
    buf.Fail("FORCE_PLATFORM:USED is " + std::to_string(num_plates) + " but there are no analog channels (ANALOG:USED)");
  const std::vector<double> types = prm.Numbers("FORCE_PLATFORM", "TYPE");
  const Param* chan = prm.Find("FORCE_PLATFORM", "CHANNEL");
  const Param* cal = prm.Find("FORCE_PLATFORM", "CAL_MATRIX");
  const std::vector<std::string> units = prm.Strings("ANALOG", "UNITS");
  if (static_cast<long>(types.size()) < num_plates)
    buf.Fail("FORCE_PLATFORM:TYPE has " + std::to_string(types.size()) + " entries for " +
             std::to_string(num_plates) + " plates (FORCE_PLATFORM:USED)");
  if (!chan || chan->numbers.empty())
    buf.Fail("FORCE_PLATFORM:CHANNEL is missing for " + std::to_string(num_plates) + " plates");
  const size_t chan_stride = chan->dims.empty() ? chan->numbers.size() : static_cast<size_t>(chan->dims[0]);
  const long zero0 = prm.Count("FORCE_PLATFORM", "ZERO", 0);
  const Param* zero_p = prm.Find("FORCE_PLATFORM", "ZERO");
  const long zero1 = zero_p && zero_p->numbers.size() >= 2 ? SafeLong(zero_p->numbers[1], 0) : 0;
  int type4_index = 0;
  for (long k = 0; k < num_plates; ++k) {
    const std::string plate_name = "plate " + std::to_string(k + 1);
    int type = types[k] >= 1 && types[k] <= 4 ? static_cast<int>(types[k]) : 0;
    if (type == 0) {
      warnings.push_back("FORCE_PLATFORM:TYPE " + std::to_string(types[k]) + " of " + plate_name +
                         " is not supported (1-4 are); its forces are NaN");
      ForcePlate nan_plate;
      nan_plate.force_N.assign(fp.num_samples, Eigen::Vector3d::Constant(kNaN));
      nan_plate.cop_m.assign(fp.num_samples, Eigen::Vector3d::Constant(kNaN));
      nan_plate.corners_m.fill(Eigen::Vector3d::Constant(kNaN));
      fp.plates.push_back(std::move(nan_plate));
      continue;
    }
    const int num_ch = type == 3 ? 8 : 6;
    if (chan_stride < static_cast<size_t>(num_ch) || chan->numbers.size() < (k + 1) * chan_stride)
      buf.Fail("FORCE_PLATFORM:CHANNEL lacks the " + std::to_string(num_ch) + " channels of " + plate_name +
               " (type " + std::to_string(type) + ")");
    std::vector<int> channels;
    for (int c = 0; c < num_ch; ++c) {
      const double idx = chan->numbers[k * chan_stride + c];
      if (!(idx >= 1 && idx <= L.num_channels))
        buf.Fail("FORCE_PLATFORM:CHANNEL of " + plate_name + " refers to analog channel " + std::to_string(idx) +
                 ", ANALOG:USED is " + std::to_string(L.num_channels));
      channels.push_back(static_cast<int>(idx) - 1);
    }
    PlateModel model = MakePlateModel(buf, prm, type, k, m_per_unit, plate_name, warnings);
    if (type == 4) {
      // CAL_MATRIX(6, 6, n), stored column by column; indexed by plate, or by type-4 plate.
      const size_t count = cal ? cal->numbers.size() / 36 : 0;
      const size_t idx = count >= static_cast<size_t>(num_plates) ? static_cast<size_t>(k) : type4_index;
      if (idx < count) {
        for (int j = 0; j < 6; ++j)
          for (int i = 0; i < 6; ++i) model.cal(i, j) = cal->numbers[idx * 36 + j * 6 + i];
      } else {
        warnings.push_back("FORCE_PLATFORM:CAL_MATRIX missing for " + plate_name + " (type 4); read as type 2");
        model.type = 2;
      }
      ++type4_index;
    }
    auto unit_of = [&](int c) { return static_cast<size_t>(channels[c]) < units.size() ? units[channels[c]] : std::string(); };
    model.moment_Nm_per_unit = NewtonMetresPerUnit(unit_of(3));
    if (model.moment_Nm_per_unit == 0) model.moment_Nm_per_unit = m_per_unit;  // N x POINT units
    model.cop_m_per_unit = MetresPerUnit(unit_of(3));
    if (model.cop_m_per_unit == 0) model.cop_m_per_unit = m_per_unit;

    AnalogChannels ch(buf, prm, L, channels);
    // FORCE_PLATFORM:ZERO: 1-based frame range averaged as a baseline; skipped when [0, 0] or when
    // the plate is loaded then (subtracting would remove the subject's weight). Type 1 COP
    // channels (4, 5) are positions and keep no baseline.
    if (zero0 >= 1 && zero1 >= zero0 && zero0 <= L.num_frames) {
      const size_t s0 = (zero0 - 1) * L.samples_per_frame;
      const size_t s1 = std::min<size_t>(zero1, L.num_frames) * L.samples_per_frame;
      Eigen::Matrix<double, 8, 1> base = Eigen::Matrix<double, 8, 1>::Zero();
      ch.ForEachSample(s0, s1, [&](size_t, const auto& v) {
        for (int c = 0; c < num_ch; ++c) base[c] += v(c);
      });
      base /= static_cast<double>(s1 - s0);
      if (model.type == 1) base[3] = base[4] = 0;
      double base_fz = base[2];
      if (model.type == 3) base_fz = base[4] + base[5] + base[6] + base[7];
      if (model.type == 4) base_fz = model.cal.row(2).dot(base.head<6>());
      if (std::abs(base_fz) <= kLoadedBaseline_N) {
        for (int c = 0; c < num_ch; ++c) ch.SetBaseline(c, base[c]);
      } else {
        warnings.push_back("FORCE_PLATFORM:ZERO frames of " + plate_name + " are loaded; no baseline removed");
      }
    }
    fp.plates.push_back(ComputePlate(model, ch));
  }
  return fp;
}

// EVENT group: Foot Strike / Foot Off of the right and left foot.
std::vector<GaitEvent> ReadEvents(const Params& prm) {
  std::vector<GaitEvent> events;
  const long used = prm.Count("EVENT", "USED", 0);
  const auto contexts = prm.Strings("EVENT", "CONTEXTS");
  const auto labels = prm.Strings("EVENT", "LABELS");
  const auto times = prm.Numbers("EVENT", "TIMES");  // (minutes, seconds) pairs
  for (long i = 0; i < used; ++i) {
    if (static_cast<size_t>(i) >= contexts.size() || static_cast<size_t>(i) >= labels.size() ||
        times.size() < static_cast<size_t>(2 * i + 2))
      break;
    const std::string ctx = ToLower(contexts[i]), label = ToLower(labels[i]);
    GaitEvent e;
    e.source = EventSource::kFile;
    if (ctx.rfind("right", 0) == 0) e.side = Side::kRight;
    else if (ctx.rfind("left", 0) == 0) e.side = Side::kLeft;
    else continue;
    if (label.find("foot strike") != std::string::npos) e.type = EventType::kHeelContact;
    else if (label.find("foot off") != std::string::npos) e.type = EventType::kToeOff;
    else continue;
    e.time_s = 60.0 * times[2 * i] + times[2 * i + 1];
    if (std::isfinite(e.time_s)) events.push_back(e);
  }
  std::stable_sort(events.begin(), events.end(), [](const GaitEvent& a, const GaitEvent& b) { return a.time_s < b.time_s; });
  return events;
}

// SUBJECT group: LABELS/VALUES; "height" -> height_m, "weight"/"mass" -> mass_kg, others lower case.
std::map<std::string, double> ReadSubject(const Params& prm) {
  std::map<std::string, double> info;
  const auto labels = prm.Strings("SUBJECT", "LABELS");
  const auto units = prm.Strings("SUBJECT", "UNITS");
  const Param* values = prm.Find("SUBJECT", "VALUES");
  if (!values || values->type == -1) return info;
  for (size_t i = 0; i < labels.size() && i < values->numbers.size(); ++i) {
    const std::string key = ToLower(Trim(labels[i]));
    const double v = values->numbers[i];
    if (key.empty() || !std::isfinite(v)) continue;
    if (key == "height") {
      const double m = i < units.size() ? MetresPerUnit(Trim(units[i])) : 0.0;
      info["height_m"] = v * (m > 0 ? m : 1.0);
    } else if (key == "weight" || key == "mass" || key == "bodymass") {
      info["mass_kg"] = v;
    } else {
      info[key] = v;
    }
  }
  return info;
}

}  // namespace

Recording ReadC3d(const std::string& path) {
  Buffer buf(path);
  const Params prm = ReadParameterSection(buf);
  Recording rec;
  rec.id = FileStem(path);
  rec.source_path = path;
  const Layout L = ReadLayout(buf, prm, rec.warnings);

  const Param* units_p = prm.Find("POINT", "UNITS");
  double m_per_unit = 1e-3;
  if (units_p) {
    const std::string units = Trim(prm.String("POINT", "UNITS"));
    m_per_unit = MetresPerUnit(units);
    if (m_per_unit == 0) buf.Fail("POINT:UNITS is '" + units + "' (allowed: mm, cm, m)");
  } else if (L.num_points > 0) {
    rec.warnings.push_back("POINT:UNITS missing; mm assumed");
  }
  if (L.num_points > 0) rec.markers = ReadMarkers(buf, prm, L, m_per_unit, rec.warnings);
  if (prm.Count("FORCE_PLATFORM", "USED", 0) > 0) rec.forces = ReadForcePlates(buf, prm, L, m_per_unit, rec.warnings);
  rec.file_events = ReadEvents(prm);
  rec.subject_info = ReadSubject(prm);
  return rec;
}

}  // namespace kneesim
