#include "sim/trace.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>

#include "layouts/errors.hpp"
#include "layouts/messages.hpp"

namespace cavsim {

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream in(line);
  for (std::string cell; std::getline(in, cell, ',');) cells.push_back(trim(cell));
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

namespace {

double metadata_number(const std::map<std::string, std::string>& meta, const std::string& key, double fallback, const std::string& path) {
  const auto it = meta.find(key);
  if (it == meta.end()) return fallback;
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !std::isfinite(v)) throw InputError(path + ": metadata " + key + ": expected a number, got \"" + it->second + "\"");
  return v;
}

// Skips blank and `#` lines and returns the header row's cells (empty when the text ends
// first), leaving line_number at the header. With `metadata`, the `#` lines must read
// "# key: value" and are collected; without, they are free comments.
std::vector<std::string> read_header(std::istream& in, const std::string& path, int& line_number, std::map<std::string, std::string>* metadata) {
  std::string line;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string t = trim(line);
    if (t.empty()) continue;
    if (t[0] != '#') return split(t);
    if (!metadata) continue;
    const size_t colon = t.find(':');
    if (colon == std::string::npos) throw InputError(path + ":" + std::to_string(line_number) + ": metadata lines read \"# key: value\"");
    (*metadata)[trim(t.substr(1, colon - 1))] = trim(t.substr(colon + 1));
  }
  return {};
}

}  // namespace

Trace parse_trace(const std::string& text, const std::string& path, const std::vector<std::string>& cavities, double max_gap_s) {
  Trace trace;
  trace.cavities = cavities;
  std::stringstream in(text);
  std::string line;
  int line_number = 0;
  const std::vector<std::string> header = read_header(in, path, line_number, &trace.metadata);
  if (header.empty()) throw InputError(path + ": empty trace (no header row)");
  const int header_line = line_number;
  VoltageTransfer volts;
  volts.zero_V = metadata_number(trace.metadata, "volt_zero_V", volts.zero_V, path);
  volts.full_V = metadata_number(trace.metadata, "volt_full_V", volts.full_V, path);
  volts.full_scale_uL_per_s = metadata_number(trace.metadata, "full_scale_uL_per_s", volts.full_scale_uL_per_s, path);
  if (!(volts.full_V != volts.zero_V)) throw InputError(path + ": metadata volt_full_V must differ from volt_zero_V");
  // Column roles.
  int time_col = -1, force_col = -1, z_col = -1;
  std::vector<int> flow_col(cavities.size(), -1);
  std::vector<bool> is_volt(cavities.size(), false);
  for (size_t c = 0; c < header.size(); ++c) {
    const std::string& h = header[c];
    const auto cavity_of = [&](const std::string& prefix, const std::string& suffix) {
      if (h.rfind(prefix, 0) != 0 || h.size() < prefix.size() + suffix.size() || h.compare(h.size() - suffix.size(), suffix.size(), suffix) != 0) return -2;
      const std::string name = h.substr(prefix.size(), h.size() - prefix.size() - suffix.size());
      for (size_t k = 0; k < cavities.size(); ++k)
        if (cavities[k] == name) return static_cast<int>(k);
      return -1;
    };
    int k = -2;
    if (std::find(header.begin(), header.begin() + c, h) != header.begin() + c)
      throw InputError(path + ":" + std::to_string(header_line) + ": column \"" + h + "\" appears twice");
    if (h == "time_s") time_col = static_cast<int>(c);
    else if (h == "force_N") force_col = static_cast<int>(c);
    else if (h == "z_mm") z_col = static_cast<int>(c);
    else if ((k = cavity_of("flow_", "_uL_per_s")) != -2 || (k = cavity_of("volt_", "")) != -2) {
      if (k < 0) throw InputError(path + ":" + std::to_string(header_line) + ": column \"" + h + "\" names no cavity of the layout");
      if (flow_col[k] >= 0) throw InputError(path + ":" + std::to_string(header_line) + ": cavity " + cavities[k] + " has two columns");
      flow_col[k] = static_cast<int>(c);
      is_volt[k] = h.rfind("volt_", 0) == 0;
    } else {
      throw InputError(path + ":" + std::to_string(header_line) + ": unknown column \"" + h + "\"");
    }
  }
  if (time_col < 0) throw InputError(path + ":" + std::to_string(header_line) + ": no time_s column");
  for (size_t k = 0; k < cavities.size(); ++k)
    if (flow_col[k] < 0) throw InputError(path + ":" + std::to_string(header_line) + ": no column flow_" + cavities[k] + "_uL_per_s (or volt_" + cavities[k] + ")");
  trace.flow_uL_per_s.assign(cavities.size(), {});
  while (std::getline(in, line)) {
    ++line_number;
    const std::string t = trim(line);
    if (t.empty()) continue;
    const std::vector<std::string> cells = split(t);
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (cells.size() != header.size())
      throw InputError(where + "expected " + std::to_string(header.size()) + " cells, found " + std::to_string(cells.size()));
    std::vector<double> v(cells.size());
    for (size_t c = 0; c < cells.size(); ++c) {
      char* end = nullptr;
      v[c] = std::strtod(cells[c].c_str(), &end);
      if (cells[c].empty() || *end != '\0') throw InputError(where + header[c] + ": not a number: \"" + cells[c] + "\"");
      if (!std::isfinite(v[c])) throw InputError(where + header[c] + ": not finite: \"" + cells[c] + "\"");
      // No bench reads 1e9 of anything (s, µL/s, V, N): such a cell is corrupt, and its
      // integral would overflow further on.
      if (std::abs(v[c]) > 1e9) throw InputError(where + header[c] + ": out of range (|value| > 1e9): \"" + cells[c] + "\"");
    }
    const double time = v[time_col];
    if (!trace.time_s.empty()) {
      if (!(time > trace.time_s.back())) throw InputError(where + "time_s " + cells[time_col] + " does not increase (repeated or going back)");
      if (time - trace.time_s.back() > max_gap_s)
        throw InputError(where + "gap of " + format_number(time - trace.time_s.back()) + " s before this sample exceeds " + format_number(max_gap_s) + " s");
    }
    trace.time_s.push_back(time);
    for (size_t k = 0; k < cavities.size(); ++k) {
      const double raw = v[flow_col[k]];
      trace.flow_uL_per_s[k].push_back(is_volt[k] ? (raw - volts.zero_V) / (volts.full_V - volts.zero_V) * volts.full_scale_uL_per_s : raw);
    }
    if (force_col >= 0) trace.force_N.push_back(v[force_col]);
    if (z_col >= 0) trace.z_mm.push_back(v[z_col]);
  }
  if (trace.time_s.empty()) throw InputError(path + ": the trace has a header but no samples");
  return trace;
}

std::string trace_csv(const Trace& trace) {
  std::ostringstream out;
  for (const auto& [key, value] : trace.metadata) out << "# " << key << ": " << value << '\n';
  out << "time_s";
  for (const std::string& c : trace.cavities) out << ",flow_" << c << "_uL_per_s";
  if (!trace.force_N.empty()) out << ",force_N";
  if (!trace.z_mm.empty()) out << ",z_mm";
  out << '\n';
  char cell[32];
  for (size_t i = 0; i < trace.time_s.size(); ++i) {
    std::snprintf(cell, sizeof cell, "%.6f", trace.time_s[i]);
    out << cell;
    for (const auto& flow : trace.flow_uL_per_s) {
      std::snprintf(cell, sizeof cell, ",%.4f", flow[i]);
      out << cell;
    }
    if (!trace.force_N.empty()) std::snprintf(cell, sizeof cell, ",%.5f", trace.force_N[i]), out << cell;
    if (!trace.z_mm.empty()) std::snprintf(cell, sizeof cell, ",%.4f", trace.z_mm[i]), out << cell;
    out << '\n';
  }
  return out.str();
}

IngestResult ingest(const Trace& trace, const IngestSettings& s) {
  const int n = static_cast<int>(trace.time_s.size()), cavities = static_cast<int>(trace.cavities.size());
  std::vector<std::vector<double>> flow = trace.flow_uL_per_s;
  if (s.mean_filter > 1)
    for (auto& f : flow) {
      std::vector<double> smooth(n);
      double sum = 0;
      for (int i = 0; i < n; ++i) {
        sum += f[i];
        if (i >= s.mean_filter) sum -= f[i - s.mean_filter];
        smooth[i] = sum / std::min(i + 1, s.mean_filter);
      }
      f = smooth;
    }
  // Rest: every cavity quiet (|flow| below the threshold) for at least rest_min_s. The
  // offset of each cavity is the least-squares line through its rest samples.
  std::vector<char> quiet(n);
  const auto mark_quiet = [&] {
    for (int i = 0; i < n; ++i) {
      quiet[i] = 1;
      for (int c = 0; c < cavities; ++c) quiet[i] = quiet[i] && std::abs(flow[c][i]) < s.contact_threshold_uL_per_s;
    }
  };
  mark_quiet();
  std::vector<char> rest(n, 0);
  for (int i = 0; i < n;) {
    int j = i;
    while (j < n && quiet[j]) ++j;
    if (j > i && trace.time_s[j - 1] - trace.time_s[i] >= s.rest_min_s) std::fill(rest.begin() + i, rest.begin() + j, 1);
    i = j == i ? i + 1 : j;
  }
  IngestResult result;
  result.rest_samples = static_cast<int>(std::count(rest.begin(), rest.end(), 1));
  const double t0 = trace.time_s.front();
  for (int c = 0; c < cavities; ++c) {
    double sw = 0, st = 0, sf = 0, stt = 0, stf = 0;
    for (int i = 0; i < n; ++i)
      if (rest[i]) {
        const double t = trace.time_s[i] - t0;
        sw += 1, st += t, sf += flow[c][i], stt += t * t, stf += t * flow[c][i];
      }
    double slope = 0, offset = 0;
    if (sw >= 2 && sw * stt - st * st > 0) {
      slope = (sw * stf - st * sf) / (sw * stt - st * st);
      offset = (sf - slope * st) / sw;
    } else if (sw >= 1) {
      offset = sf / sw;
    }
    result.offset_uL_per_s.push_back(offset);
    result.drift_uL_per_s2.push_back(slope);
    for (int i = 0; i < n; ++i) flow[c][i] -= offset + slope * (trace.time_s[i] - t0);
  }
  mark_quiet();  // on the corrected flow, as contact detection below
  // Presses: contact when any cavity passes the threshold; volume = −∫flow (trapezoid);
  // the release starts at the first strongly negative flow, and the press ends when the
  // cavities are quiet again; the volume is re-zeroed there.
  int i = 0;
  while (i < n) {
    bool contact = false;
    for (int c = 0; c < cavities; ++c) contact = contact || flow[c][i] > s.contact_threshold_uL_per_s;
    if (!contact) {
      ++i;
      continue;
    }
    Press press;
    press.start_s = trace.time_s[i];
    // Integrate from the sample before the crossing: the flow there is already rising.
    // The volumes are read at the last quiet sample before the release, so that the
    // release's onset (lagged and filtered) is not counted.
    std::vector<double> volume(cavities, 0.0), at_quiet(cavities, 0.0), peak(cavities, 0.0);
    int k = std::max(i - 1, 0), quiet_k = k, release = -1;
    for (; k + 1 < n; ++k) {
      bool releasing = false;
      for (int c = 0; c < cavities; ++c) {
        peak[c] = std::max(peak[c], flow[c][k]);
        releasing = releasing || flow[c][k + 1] < -std::max(s.release_threshold_uL_per_s, s.release_fraction * peak[c]);
      }
      if (releasing) {
        release = k;
        break;
      }
      const double dt = trace.time_s[k + 1] - trace.time_s[k];
      for (int c = 0; c < cavities; ++c) volume[c] -= 0.5 * dt * (flow[c][k] + flow[c][k + 1]);
      if (quiet[k + 1]) at_quiet = volume, quiet_k = k + 1;
    }
    // No quiet sample before the release (a press released without a hold): read the
    // volumes where the release starts.
    if (quiet_k == std::max(i - 1, 0)) at_quiet = volume, quiet_k = k, press.held = false;
    press.released = release >= 0;
    press.hold_s = trace.time_s[quiet_k];
    press.volume_change_uL = at_quiet;
    int end = release < 0 ? n - 1 : release + 1;
    while (end + 1 < n && !quiet[end]) ++end;
    press.end_s = trace.time_s[end];
    if (!trace.force_N.empty()) {
      // The force of the hold where the volumes are read: the median over the quiet samples
      // up to there. A peak over hundreds of noisy samples is biased upwards (by about 3σ
      // of the load cell: +0.5 % at 3.3 N on the bench model); a mean is pulled down by the
      // carriage's last small steps, whose flows may stay under the threshold, and by the
      // start of the release, which the lagging flow sensor shows only later.
      press.has_force = true;
      int hold_from = quiet_k;
      while (hold_from - 1 > i && quiet[hold_from - 1]) --hold_from;
      std::vector<double> held(trace.force_N.begin() + hold_from, trace.force_N.begin() + quiet_k + 1);
      std::nth_element(held.begin(), held.begin() + held.size() / 2, held.end());
      press.force_N = held[held.size() / 2];
      for (int j = i; j <= end; ++j) press.peak_force_N = std::max(press.peak_force_N, trace.force_N[j]);
    }
    result.presses.push_back(press);
    i = end + 1;
  }
  return result;
}

std::vector<std::string> ingest_warnings(const IngestResult& result) {
  std::vector<std::string> warnings;
  if (result.rest_samples == 0) warnings.push_back("no rest period: the flows are not corrected for offset and drift");
  for (size_t k = 0; k < result.presses.size(); ++k) {
    const std::string press = "press " + std::to_string(k + 1) + ": ";
    if (!result.presses[k].released) warnings.push_back(press + "not released before the trace ends");
    if (!result.presses[k].held) warnings.push_back(press + "no quiet hold: volumes read where the release starts");
  }
  return warnings;
}

Trace record_flows(const std::vector<std::vector<double>>& volume, double dt, const std::vector<std::string>& cavities, const FlowSensorModel& m,
                   unsigned seed) {
  std::mt19937 random(seed);
  std::normal_distribution<double> gauss;
  const int cav = static_cast<int>(cavities.size()), steps = static_cast<int>(volume.front().size());
  const double fs = m.full_scale_uL_per_s;
  Trace trace;
  trace.cavities = cavities;
  trace.flow_uL_per_s.assign(cav, {});
  const double sample_dt = 1.0 / m.sampling_hz;
  for (int c = 0; c < cav; ++c) {
    // Per cavity: a gain error (repeatability, 3σ = repeatability_fs) and a linear offset
    // drift ending within ±drift_max over the trace.
    const double gain = 1 + m.repeatability_fs / 3 * gauss(random);
    const double drift_end = std::clamp(m.drift_max_uL_per_s * gauss(random) / 2, -m.drift_max_uL_per_s, m.drift_max_uL_per_s);
    const double duration = dt * (steps - 1);
    double next_sample = 0;
    std::vector<double> stage(std::max(1, m.lag_stages), 0.0);
    const double blend = m.stage_time_s > 0 ? 1 - std::exp(-dt / m.stage_time_s) : 1.0;  // exact for a held input
    std::vector<double> raw;
    for (int k = 0; k + 1 < steps; ++k) {
      const double t = k * dt;
      double lagged = -(volume[c][k + 1] - volume[c][k]) / dt;  // positive when air leaves
      for (double& state : stage) lagged = state += blend * (lagged - state);
      // Accuracy: a bowed error within ±accuracy_fs·FS, larger for negative flow.
      const double x = std::clamp(lagged / fs, -1.0, 1.0);
      const double bow = m.accuracy_fs * fs * x * x * (x >= 0 ? 0.6 : -1.0);
      double reading = gain * lagged + bow + drift_end * t / std::max(duration, dt);
      if (t + 1e-12 >= next_sample) {
        reading += m.white_noise_uL_per_s * gauss(random);
        raw.push_back(std::clamp(reading, -fs, fs));
        if (c == 0) trace.time_s.push_back(t);
        next_sample += sample_dt;
      }
    }
    // The microcontroller's moving mean over the last mean_filter frames.
    std::vector<double>& out = trace.flow_uL_per_s[c];
    const int window = std::max(1, m.mean_filter);
    double sum = 0;
    for (size_t i = 0; i < raw.size(); ++i) {
      sum += raw[i];
      if (static_cast<int>(i) >= window) sum -= raw[i - window];
      out.push_back(sum / std::min<int>(i + 1, window));
    }
  }
  return trace;
}

std::vector<RecordedPress> parse_recorded_presses(const std::string& text, const std::string& path, const std::vector<std::string>& cavities) {
  std::stringstream in(text);
  std::string line;
  int line_number = 0;
  const std::vector<std::string> header = read_header(in, path, line_number, nullptr);
  if (header.empty()) throw InputError(path + ": no header row");
  const std::string at_header = path + ":" + std::to_string(line_number) + ": ";
  const int n_cav = static_cast<int>(cavities.size());
  // Column role: 0 x, 1 y, 2 force, 3 force std, 10 + c volume of cavity c, 10 + n + c its std.
  std::vector<int> role(header.size(), -1);
  for (size_t k = 0; k < header.size(); ++k) {
    const std::string& h = header[k];
    if (h == "x_mm") role[k] = 0;
    else if (h == "y_mm") role[k] = 1;
    else if (h == "force_N") role[k] = 2;
    else if (h == "force_std_N") role[k] = 3;
    for (int c = 0; c < n_cav; ++c) {
      if (h == "dV_" + cavities[c] + "_uL") role[k] = 10 + c;
      if (h == "dV_" + cavities[c] + "_std_uL") role[k] = 10 + n_cav + c;
    }
    if (role[k] < 0) throw InputError(at_header + "unknown column \"" + h + "\" (cavities are named by the layout)");
    if (std::find(role.begin(), role.begin() + k, role[k]) != role.begin() + k) throw InputError(at_header + "column \"" + h + "\" appears twice");
  }
  for (int required : {0, 1, 2})
    if (std::find(role.begin(), role.end(), required) == role.end())
      throw InputError(at_header + "missing column " + std::string(required == 0 ? "x_mm" : required == 1 ? "y_mm" : "force_N"));
  if (std::none_of(role.begin(), role.end(), [&](int r) { return r >= 10 && r < 10 + n_cav; }))
    throw InputError(at_header + "no dV_<cavity>_uL column: nothing to calibrate against");
  std::vector<RecordedPress> presses;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const std::vector<std::string> cells = split(t);
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (cells.size() != header.size()) throw InputError(where + "expected " + std::to_string(header.size()) + " cells, found " + std::to_string(cells.size()));
    RecordedPress p;
    p.line = line_number;
    p.volume_uL.assign(n_cav, std::nan(""));
    p.volume_std_uL.assign(n_cav, 0.0);
    for (size_t k = 0; k < cells.size(); ++k) {
      char* end = nullptr;
      const double v = std::strtod(cells[k].c_str(), &end);
      if (cells[k].empty() || *end != '\0' || !std::isfinite(v)) throw InputError(where + header[k] + ": not a finite number: \"" + cells[k] + "\"");
      const int r = role[k];
      if ((r == 3 || r >= 10 + n_cav) && v < 0) throw InputError(where + header[k] + ": a standard deviation cannot be negative (0: the layout's noise model)");
      if (r == 0) p.x_mm = v;
      else if (r == 1) p.y_mm = v;
      else if (r == 2) p.force_N = v;
      else if (r == 3) p.force_std_N = v;
      else if (r < 10 + n_cav) p.volume_uL[r - 10] = v;
      else p.volume_std_uL[r - 10 - n_cav] = v;
    }
    if (!(p.force_N > 0)) throw InputError(where + "force_N must be > 0");
    presses.push_back(p);
  }
  if (presses.empty()) throw InputError(path + ": no presses after the header");
  return presses;
}

}  // namespace cavsim
