// Trace files: parsing errors with line numbers, ingestion against exact integrals, and the
// sensor-model round trip.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <functional>

#include "layouts/errors.hpp"
#include "sim/trace.hpp"

using namespace cavsim;

namespace {
std::string failure(const std::string& text) {
  try {
    parse_trace(text, "t.csv", {"a", "b"});
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("trace parsing: bad files name the line and the reason") {
  const std::string header = "# layout: x\ntime_s,flow_a_uL_per_s,flow_b_uL_per_s\n";
  CHECK(failure("").find("empty trace") != std::string::npos);
  CHECK(failure(header).find("no samples") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.01,1,2\n0.01,1,2\n").find("t.csv:5: time_s 0.01 does not increase") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.02,1,2\n0.01,1,2\n").find("t.csv:5:") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.01,nan,2\n").find("t.csv:4: flow_a_uL_per_s: not finite") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.01,1.7e308,2\n").find("t.csv:4: flow_a_uL_per_s: out of range") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.01,x,2\n").find("t.csv:4: flow_a_uL_per_s: not a number") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.01,1\n").find("t.csv:4: expected 3 cells") != std::string::npos);
  CHECK(failure(header + "0,1,2\n0.5,1,2\n").find("t.csv:4: gap of") != std::string::npos);
  CHECK(failure("time_s,flow_a_uL_per_s\n0,1\n").find("t.csv:1: no column flow_b_uL_per_s") != std::string::npos);
  CHECK(failure("time_s,flow_a_uL_per_s,flow_b_uL_per_s,flow_c_uL_per_s\n").find("names no cavity") != std::string::npos);
  CHECK(failure("time_s,flow_a_uL_per_s,flow_b_uL_per_s,pressure\n").find("unknown column \"pressure\"") != std::string::npos);
  CHECK(failure("# nonsense\ntime_s\n").find("t.csv:1: metadata") != std::string::npos);
}

TEST_CASE("trace parsing: sensor voltages are converted with the stated transfer") {
  const Trace t = parse_trace("# volt_zero_V: 0.5\n# volt_full_V: 2.5\ntime_s,volt_a,flow_b_uL_per_s\n0,1.5,3\n0.01,0.25,4\n", "v.csv", {"a", "b"});
  CHECK(t.flow_uL_per_s[0][0] == Approx(0.5 * 1666.7));
  CHECK(t.flow_uL_per_s[0][1] == Approx(-0.125 * 1666.7));
  CHECK(t.flow_uL_per_s[1][1] == 4);
}

TEST_CASE("ingestion removes offset and drift and integrates each press exactly") {
  // 230 Hz; offset 1 µL/s plus drift 0.1 µL/s² on cavity a; two presses: a flow plateau
  // of 40 µL/s for 0.5 s (a press of -20 µL), a hold, then a release at -200 µL/s.
  Trace t;
  t.cavities = {"a"};
  t.flow_uL_per_s.assign(1, {});
  const double dt = 1.0 / 230;
  for (int k = 0; k < 230 * 8; ++k) {
    const double time = k * dt;
    double flow = 0;
    for (double start : {1.0, 4.5}) {
      if (time >= start && time < start + 0.5) flow = 40;
      if (time >= start + 1.5 && time < start + 1.6) flow = -200;
    }
    t.time_s.push_back(time);
    t.flow_uL_per_s[0].push_back(flow + 1 + 0.1 * time);
  }
  const IngestResult r = ingest(t, IngestSettings{});
  REQUIRE(r.presses.size() == 2);
  CHECK(r.offset_uL_per_s[0] == Approx(1).epsilon(1e-9));
  CHECK(r.drift_uL_per_s2[0] == Approx(0.1).epsilon(1e-9));
  for (const Press& p : r.presses) {
    // Sampled plateau of 115 samples at 40 µL/s, trapezoid edges: 115·dt·40 exactly.
    CHECK(p.volume_change_uL[0] == Approx(-115 * dt * 40).epsilon(1e-9));
    CHECK(p.hold_s < p.end_s);
    CHECK(p.released);
    CHECK(p.held);
  }
  CHECK(r.rest_samples > 230 * 4);  // 8 s less the two presses of about 1.6 s each
}

TEST_CASE("ingestion flags a press that is never released, one without a hold, and a trace without rest") {
  const double dt = 1.0 / 230;
  const auto trace_of = [&](const std::function<double(double)>& flow, double duration_s) {
    Trace t;
    t.cavities = {"a"};
    t.flow_uL_per_s.assign(1, {});
    for (int k = 0; k * dt < duration_s; ++k) t.time_s.push_back(k * dt), t.flow_uL_per_s[0].push_back(flow(k * dt));
    return t;
  };
  // Rest, then a press that holds until the trace ends.
  const IngestResult open = ingest(trace_of([](double t) { return t >= 1 && t < 1.5 ? 40.0 : 0.0; }, 3), IngestSettings{});
  REQUIRE(open.presses.size() == 1);
  CHECK(!open.presses[0].released);
  CHECK(open.presses[0].held);
  // Rest, a press, and its release at once: no quiet hold between them.
  const IngestResult unheld = ingest(trace_of([](double t) { return t >= 1 && t < 1.5 ? 40.0 : t >= 1.5 && t < 1.6 ? -200.0 : 0.0; }, 3), IngestSettings{});
  REQUIRE(unheld.presses.size() == 1);
  CHECK(unheld.presses[0].released);
  CHECK(!unheld.presses[0].held);
  CHECK(unheld.rest_samples > 0);
  // Never quiet for the 0.2 s an offset estimate needs.
  const IngestResult restless = ingest(trace_of([](double t) { return std::fmod(t, 0.3) < 0.15 ? 40.0 : -200.0; }, 1.2), IngestSettings{});
  CHECK(restless.rest_samples == 0);
  CHECK(ingest_warnings(open) == std::vector<std::string>{"press 1: not released before the trace ends"});
  CHECK(ingest_warnings(unheld) == std::vector<std::string>{"press 1: no quiet hold: volumes read where the release starts"});
  REQUIRE(!ingest_warnings(restless).empty());
  CHECK(ingest_warnings(restless).front() == "no rest period: the flows are not corrected for offset and drift");
}

TEST_CASE("sensor round trip: ingestion recovers the true volumes within the sensor's accuracy") {
  // Two cavities pressed in 0.04 mm-like staircases to -30 and -1.5 µL, held, released.
  const double dt = 1.0 / 2300;
  std::vector<std::vector<double>> v(2);
  const std::vector<double> target = {-30, -1.5};
  const auto push = [&](double fa, double fb) { v[0].push_back(fa * target[0]), v[1].push_back(fb * target[1]); };
  for (int rep = 0; rep < 2; ++rep) {
    for (int k = 0; k < 2300; ++k) push(0, 0);
    for (int step = 1; step <= 10; ++step)
      for (int k = 0; k < 230; ++k) push(std::min(1.0 * step, step - 1 + k / 46.0) / 10, std::min(1.0 * step, step - 1 + k / 46.0) / 10);
    for (int k = 0; k < 2300; ++k) push(1, 1);
    for (int k = 0; k < 230; ++k) push(1 - k / 230.0, 1 - k / 230.0);
  }
  for (int k = 0; k < 2300; ++k) push(0, 0);
  const FlowSensorModel sensor;
  const Trace a = record_flows(v, dt, {"a", "b"}, sensor, 4), b = record_flows(v, dt, {"a", "b"}, sensor, 4), c = record_flows(v, dt, {"a", "b"}, sensor, 5);
  CHECK(a.flow_uL_per_s == b.flow_uL_per_s);  // seeded: reproducible
  CHECK(a.flow_uL_per_s != c.flow_uL_per_s);
  const IngestResult r = ingest(a, IngestSettings{});
  REQUIRE(r.presses.size() == 2);
  for (const Press& p : r.presses)
    for (int cav = 0; cav < 2; ++cav) {
      INFO("cavity " << cav << ": " << p.volume_change_uL[cav] << " vs " << target[cav]);
      // Stated accuracy ±5 % of the reading, plus the offset drift over a press (≤ 2.5 µL/s
      // drift, removed to its fitted line) bounded by 0.2 µL.
      CHECK(std::abs(p.volume_change_uL[cav] - target[cav]) <= 0.05 * std::abs(target[cav]) + 0.2);
    }
}

TEST_CASE("recorded presses: the shipped Table I file parses, and bad files name line and reason") {
  std::ifstream in(std::string(CAVSIM_SOURCE_DIR) + "/layouts/recorded/pad_table1.csv");
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  const std::vector<RecordedPress> table1 = parse_recorded_presses(text, "pad_table1.csv", {"left", "bottom", "right", "top"});
  REQUIRE(table1.size() == 3);
  CHECK(table1[2].force_N == 9.42);
  CHECK(table1[2].volume_uL[0] == -114.54);
  CHECK(table1[2].volume_std_uL[0] == 0.54);
  CHECK(std::isnan(table1[2].volume_uL[1]));  // not measured
  const auto error = [](const std::string& t) {
    try {
      parse_recorded_presses(t, "p.csv", {"a"});
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK(error("x_mm,y_mm,force_N,dV_b_uL\n").find("p.csv:1: unknown column \"dV_b_uL\"") != std::string::npos);
  CHECK(error("x_mm,force_N\n").find("missing column y_mm") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N\n1,2,1\n").find("p.csv:1: no dV_<cavity>_uL column") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N,dV_a_uL,dV_a_uL\n").find("appears twice") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N,dV_a_uL\n1,2,x,-1\n").find("p.csv:2: force_N: not a finite number") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N,dV_a_uL\n1,2,-1,-1\n").find("p.csv:2: force_N must be > 0") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N,dV_a_uL\n").find("no presses") != std::string::npos);
  CHECK(error("x_mm,y_mm,force_N,dV_a_uL,dV_a_std_uL\n1,2,1,-1,-0.1\n").find("p.csv:2: dV_a_std_uL: a standard deviation cannot be negative") != std::string::npos);
}

TEST_CASE("sensor model: its amplitude response follows the paper's Table II") {
  // Sine volumes at each frequency of Table II through the sensor model without noise,
  // drift, gain error or filter; the amplitude of the recorded flow against the input's.
  const double freqs[] = {30, 40, 50, 60, 70, 80, 90, 100}, table_db[] = {-13, -18, -31, -36, -38, -47, -55, -60};
  FlowSensorModel sensor;
  sensor.white_noise_uL_per_s = sensor.drift_max_uL_per_s = sensor.repeatability_fs = sensor.accuracy_fs = 0;
  sensor.mean_filter = 1;
  sensor.sampling_hz = 20000;
  const double dt = 1.0 / 40000, pi = 3.14159265358979323846;
  double model_db[8], offset = 0;
  for (int f = 0; f < 8; ++f) {
    std::vector<std::vector<double>> v(1);
    for (int k = 0; k < 40000; ++k) v[0].push_back(0.01 * std::sin(2 * pi * freqs[f] * k * dt));
    const Trace t = record_flows(v, dt, {"a"}, sensor, 1);
    double peak = 0;
    for (size_t i = t.time_s.size() / 2; i < t.time_s.size(); ++i) peak = std::max(peak, std::abs(t.flow_uL_per_s[0][i]));
    model_db[f] = 20 * std::log10(peak / (0.01 * 2 * pi * freqs[f]));
    offset += (table_db[f] - model_db[f]) / 8;
  }
  double rms = 0;
  for (int f = 0; f < 8; ++f) rms += std::pow(table_db[f] - model_db[f] - offset, 2) / 8;
  CHECK(std::sqrt(rms) < 2.5);  // the fit's 2.1 dB, plus the discrete filter's small deviation
}
