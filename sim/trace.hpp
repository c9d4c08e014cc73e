#pragma once
// Bench traces: the CSV format (README, "Trace files"), ingestion into presses with
// volumes, and the air-flow sensor model that synthesises traces from the forward model.
// Units: s, µL, µL/s, N, mm. A flow is positive when air leaves the cavity (a press); a
// volume change is negative when the cavity shrinks.
#include <map>
#include <string>
#include <vector>

#include "layouts/layout.hpp"

namespace cavsim {

struct Trace {
  std::map<std::string, std::string> metadata;     // "# key: value" lines before the header
  std::vector<std::string> cavities;               // in column order
  std::vector<double> time_s;
  std::vector<std::vector<double>> flow_uL_per_s;  // per cavity, per sample
  std::vector<double> force_N, z_mm;               // per sample, or empty when not recorded
};

// Omron D6F-P0001A1 read through the bench's ADC: flow = (V − zero_V)/(full_V − zero_V) ·
// full scale, in both directions (ASSUMPTION: the paper shows negative flow on release;
// the data sheet's 0.5-2.5 V span for 0-0.1 L/min is kept for positive flow).
struct VoltageTransfer {
  double zero_V = 0.5, full_V = 2.5, full_scale_uL_per_s = 1666.7;
};

// Reads a trace. cavities: the layout's names (every one must have a flow_ or volt_ column;
// extra columns are an error). Throws InputError "<path>:<line>: <reason>" for a missing
// header, unknown or missing columns, non-numeric or non-finite cells, time that does not
// increase, gaps longer than max_gap_s, or no samples.
// Text without its leading and trailing blanks (spaces, tabs, carriage returns).
std::string trim(const std::string& s);
// The comma-separated cells of a line, each trimmed; a trailing comma gives an empty last cell.
std::vector<std::string> split(const std::string& line);

Trace parse_trace(const std::string& text, const std::string& path, const std::vector<std::string>& cavities, double max_gap_s = 0.1);

// The CSV text of a trace (metadata, header, one row per sample).
std::string trace_csv(const Trace& trace);

struct IngestSettings {
  double contact_threshold_uL_per_s = ContactDetection{}.threshold_uL_per_s;  // a layout's [sensor] contact_threshold_uL_per_s
  // A release ("strong negative flow", paper Sec. III-F): some cavity's flow below
  // −max(release_threshold, release_fraction × that cavity's peak flow in the press).
  double release_threshold_uL_per_s = 10;  // ASSUMPTION
  double release_fraction = 0.5;           // ASSUMPTION: releases are faster than presses
  double rest_min_s = 0.2;                 // quiet stretch long enough to estimate the offset
  int mean_filter = 0;                     // extra moving-mean window (samples); 0: none
};

struct Press {
  double start_s = 0, end_s = 0;            // contact detected; release over
  double hold_s = 0;                        // where the volumes were read (before the release)
  std::vector<double> volume_change_uL;     // per cavity at the hold
  double force_N = 0;                       // median recorded force over the quiet hold up to hold_s (when recorded)
  double peak_force_N = 0;                  // largest recorded force of the press
  bool has_force = false;
  bool released = true;                     // a release was seen before the trace ended
  bool held = true;                         // the volumes were read at a quiet hold (else where the release starts)
};
struct IngestResult {
  std::vector<Press> presses;
  std::vector<double> offset_uL_per_s;      // per cavity at the first sample
  std::vector<double> drift_uL_per_s2;      // per cavity: slope of the offset
  int rest_samples = 0;                     // samples of the rest periods the offset and drift come from (0: none, no correction)
};

// Offset and drift from the rest periods (least-squares line per cavity), optional mean
// filter, contact by the flow threshold, flow integrated to volume, a release detected from
// the strong negative flow and the volume re-zeroed there; one Press per contact.
IngestResult ingest(const Trace& trace, const IngestSettings& settings);
// What a reader should know before trusting an ingestion's volumes, one text each: no rest
// period (no offset or drift correction), a press not released before the trace ends, a
// press without a quiet hold (its volumes read where its release starts).
std::vector<std::string> ingest_warnings(const IngestResult& result);

// The flow sensor between the true flow and the recorded samples.
struct FlowSensorModel {
  double full_scale_uL_per_s = 1666.7;  // 0.1 L/min (data sheet)
  double accuracy_fs = 0.05;            // ±5 % FS, non-linear: bowed, larger for negative flow
  double repeatability_fs = 0.01;       // ±1 % (3σ) relative gain error of the readings, drawn once per cavity and trace (the data sheet's ±1 % FS taken as relative)
  double white_noise_uL_per_s = 0.5;    // ASSUMPTION: sample noise well under the 5 µL/s threshold
  double drift_max_uL_per_s = 2.5;      // paper Sec. III-E: offset drift up to 2.5 µL/s
  // Thermal response: lag_stages identical first-order stages. Six stages of 5.17 ms fit the
  // paper's Table II (30-100 Hz, -13 to -60 dB) within 2.1 dB rms after a free reference
  // gain; their step response reaches 90 % after ~0.054 s (paper Sec. III-F: ~0.05 s).
  int lag_stages = 6;
  double stage_time_s = 0.00517;
  double sampling_hz = 230;             // paper: about 230 frames per second
  int mean_filter = 5;                  // paper: 5-frame mean on the microcontroller
};

// Synthesises the recorded flows from true cavity volumes v_c(t) (µL) given at a fine time
// step dt_s (volume_uL[c][k] at t = k·dt_s): thermal lag, non-linear accuracy, a gain
// error per cavity and trace (repeatability), offset drift and white noise (seeded), saturation at full scale,
// sampling and the mean filter. Returns samples at sampling_hz with their times.
Trace record_flows(const std::vector<std::vector<double>>& volume_uL, double dt_s, const std::vector<std::string>& cavities,
                   const FlowSensorModel& sensor, unsigned seed);

// Recorded presses (position, force, volumes of some or all cavities), e.g. the paper's
// Table I in layouts/recorded/: CSV with `# key: value` metadata, then a header with
// x_mm, y_mm, force_N, optional force_std_N, and per measured cavity dV_<cavity>_uL with an
// optional dV_<cavity>_std_uL. Cavities without a column were not measured.
struct RecordedPress {
  double x_mm = 0, y_mm = 0, force_N = 0;
  double force_std_N = 0;  // read for the record; the fits weight the volumes only
  std::vector<double> volume_uL, volume_std_uL;  // per layout cavity; NaN where not measured
  int line = 0;  // of the file, for messages
};
// Throws InputError "<path>:<line>: <reason>" for unknown cavities or columns, missing
// required columns, non-numeric or non-finite cells, or no rows.
std::vector<RecordedPress> parse_recorded_presses(const std::string& text, const std::string& path, const std::vector<std::string>& cavities);

}  // namespace cavsim
