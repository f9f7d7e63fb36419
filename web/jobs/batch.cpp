#include "web/jobs/batch.h"
#include "core/error.h"
#include "core/params.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

#include "web/api_error.h"

namespace kneesim::web {
namespace {

using nlohmann::json;

double Round12(double v) {
  if (v == 0 || !std::isfinite(v)) return v;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.12g", v);
  return std::strtod(buf, nullptr);
}

// A run count as an integer ("1000000001", not "1e+09").
std::string Count(double n) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.0f", n);
  return buf;
}

double FiniteNumber(const json& j, const std::string& field) {
  if (!j.is_number()) throw ApiError(400, "wrong_type", field, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw ApiError(400, "not_finite", field, "must be a finite number");
  return v;
}

// The values of one grid axis: a non-empty list, or {from, to, step}.
std::vector<json> AxisValues(const json& axis, const std::string& field, size_t max_runs) {
  std::vector<json> out;
  if (axis.is_array()) {
    if (axis.empty()) throw ApiError(400, "invalid_value", field, "a grid axis needs at least one value");
    for (const auto& v : axis) out.push_back(v);
    return out;
  }
  if (axis.is_object()) {
    for (auto it = axis.begin(); it != axis.end(); ++it)
      if (it.key() != "from" && it.key() != "to" && it.key() != "step")
        throw ApiError(400, "unknown_field", field + "." + it.key(), "a range has only from, to and step");
    for (const char* k : {"from", "to", "step"})
      if (!axis.contains(k)) throw ApiError(400, "missing_field", field + "." + k, "a range needs from, to and step");
    const double from = FiniteNumber(axis["from"], field + ".from");
    const double to = FiniteNumber(axis["to"], field + ".to");
    const double step = FiniteNumber(axis["step"], field + ".step");
    const double n = step > 0 ? std::floor((to - from) / step + 1e-9) + 1 : 0;
    if (n > static_cast<double>(max_runs))
      throw ApiError(413, "too_many_runs", field,
                     "the range has " + Count(n) + " values; a job holds at most " + std::to_string(max_runs) + " runs");
    for (double v : RangeValues(from, to, step, field)) out.push_back(v);
    return out;
  }
  throw ApiError(400, "wrong_type", field, "a grid axis is a list of values or {\"from\", \"to\", \"step\"}");
}

void Flatten(const json& j, const std::string& prefix, std::map<std::string, json>& out) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) Flatten(*it, prefix.empty() ? it.key() : prefix + "." + it.key(), out);
  } else {
    out[prefix] = j;
  }
}

std::string CsvCell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v.get<double>());
    return buf;
  }
  std::string s = v.is_string() ? v.get<std::string>() : v.dump();
  if (s.find_first_of(",\"\n") != std::string::npos) {
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  return s;
}

}  // namespace

std::vector<double> RangeValues(double from, double to, double step, const std::string& field) {
  if (!(step > 0)) throw ApiError(400, "out_of_range", field + ".step", "must be > 0, got " + FormatNumber(step));
  if (!(to >= from))
    throw ApiError(400, "out_of_range", field + ".to", "must be >= from (" + FormatNumber(from) + "), got " + FormatNumber(to));
  std::vector<double> v;
  const long n = static_cast<long>(std::floor((to - from) / step + 1e-9)) + 1;
  for (long i = 0; i < n; ++i) v.push_back(Round12(from + static_cast<double>(i) * step));
  return v;
}

void MergeInto(json& base, const json& patch) {
  for (auto it = patch.begin(); it != patch.end(); ++it) {
    if (it->is_object() && base.contains(it.key()) && base[it.key()].is_object()) {
      MergeInto(base[it.key()], *it);
    } else {
      base[it.key()] = *it;
    }
  }
}

std::vector<json> ExpandBatchSpec(const json& spec, size_t max_runs) {
  if (!spec.is_object()) throw ApiError(400, "wrong_type", "", "a batch spec is a JSON object {\"base\", \"grid\" | \"runs\"}");
  for (auto it = spec.begin(); it != spec.end(); ++it)
    if (it.key() != "base" && it.key() != "grid" && it.key() != "runs" && it.key() != "name")
      throw ApiError(400, "unknown_field", it.key(), "a batch spec has only base, grid, runs and name");
  if (spec.contains("name") && !spec["name"].is_string()) throw ApiError(400, "wrong_type", "name", "must be a string");
  const json base = spec.value("base", json::object());
  if (!base.is_object()) throw ApiError(400, "wrong_type", "base", "must be an object (a simulate body)");
  if (spec.contains("grid") && spec.contains("runs"))
    throw ApiError(400, "invalid_value", "runs", "give either runs or grid, not both");
  std::vector<json> out;
  if (spec.contains("runs")) {
    const json& runs = spec["runs"];
    if (!runs.is_array()) throw ApiError(400, "wrong_type", "runs", "must be a list of simulate bodies");
    if (runs.empty()) throw ApiError(400, "invalid_value", "runs", "the list of runs is empty");
    if (runs.size() > max_runs)
      throw ApiError(413, "too_many_runs", "runs",
                     "the spec has " + std::to_string(runs.size()) + " runs; a job holds at most " + std::to_string(max_runs));
    for (size_t i = 0; i < runs.size(); ++i) {
      if (!runs[i].is_object()) throw ApiError(400, "wrong_type", "runs[" + std::to_string(i) + "]", "must be an object");
      json b = base;
      MergeInto(b, runs[i]);
      out.push_back(std::move(b));
    }
    return out;
  }
  if (!spec.contains("grid")) return {base};
  const json& grid = spec["grid"];
  if (!grid.is_object() || grid.empty())
    throw ApiError(400, "wrong_type", "grid", "must be an object of dotted names to value lists or ranges");
  std::vector<std::pair<std::string, std::vector<json>>> axes;
  double total = 1;
  for (auto it = grid.begin(); it != grid.end(); ++it) {  // nlohmann::json keeps keys sorted
    axes.push_back({it.key(), AxisValues(*it, "grid." + it.key(), max_runs)});
    total *= static_cast<double>(axes.back().second.size());
  }
  if (total > static_cast<double>(max_runs))
    throw ApiError(413, "too_many_runs", "grid",
                   "the grid has " + Count(total) + " runs; a job holds at most " + std::to_string(max_runs));
  std::vector<size_t> idx(axes.size(), 0);
  for (size_t r = 0; r < static_cast<size_t>(total); ++r) {
    json b = base;
    for (size_t a = 0; a < axes.size(); ++a) SetDotted(b, axes[a].first, axes[a].second[idx[a]]);
    out.push_back(std::move(b));
    for (size_t a = axes.size(); a-- > 0;) {  // odometer, last axis fastest
      if (++idx[a] < axes[a].second.size()) break;
      idx[a] = 0;
    }
  }
  return out;
}

std::string BatchResultsCsv(const std::vector<json>& outputs) {
  std::vector<std::map<std::string, json>> params(outputs.size()), summaries(outputs.size());
  std::set<std::string> pkeys, skeys;
  for (size_t i = 0; i < outputs.size(); ++i) {
    Flatten(outputs[i].value("parameters", json::object()), "", params[i]);
    Flatten(outputs[i].value("summary", json::object()), "", summaries[i]);
    for (const auto& [k, v] : params[i]) pkeys.insert(k);
    for (const auto& [k, v] : summaries[i]) skeys.insert(k);
  }
  std::ostringstream out;
  out << "run";
  for (const auto& k : pkeys) out << ',' << k;
  for (const auto& k : skeys) out << ',' << k;
  out << ",error\n";
  for (size_t i = 0; i < outputs.size(); ++i) {
    out << outputs[i].value("run", static_cast<int>(i));
    for (const auto& k : pkeys) out << ',' << (params[i].count(k) ? CsvCell(params[i][k]) : "");
    for (const auto& k : skeys) out << ',' << (summaries[i].count(k) ? CsvCell(summaries[i][k]) : "");
    out << ',' << CsvCell(outputs[i].value("error", json()));
    out << '\n';
  }
  return out.str();
}

}  // namespace kneesim::web
