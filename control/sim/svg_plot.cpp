#include "control/sim/svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace craneassist::sim {

namespace {

constexpr double kWidth = 900, kPanelHeight = 260, kLeft = 70, kRight = 160, kTop = 40, kGap = 50;

std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else out += c;
  }
  return out;
}

}  // namespace

void writeSvgPlot(const std::string& path, const std::string& title, const std::vector<double>& time,
                  const std::vector<PlotPanel>& panels) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("--plot: cannot write '" + path + "'");
  const double height = kTop + panels.size() * (kPanelHeight + kGap);
  const double t0 = time.empty() ? 0 : time.front(), t1 = time.empty() ? 1 : std::max(time.back(), t0 + 1e-9);
  const double plot_w = kWidth - kLeft - kRight;
  out << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kWidth << "\" height=\"" << height
      << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
      << "<text x=\"" << kLeft << "\" y=\"22\" font-size=\"16\">" << escape(title) << "</text>\n";
  for (std::size_t p = 0; p < panels.size(); ++p) {
    const PlotPanel& panel = panels[p];
    const double top = kTop + p * (kPanelHeight + kGap), bottom = top + kPanelHeight - 20;
    double lo = 1e300, hi = -1e300;
    for (const PlotSeries& s : panel.series) {
      for (double v : s.values) {
        if (std::isfinite(v)) {
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
      }
    }
    if (lo > hi) lo = 0, hi = 1;
    if (hi - lo < 1e-9) hi = lo + 1;
    const double pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
    const auto x = [&](double t) { return kLeft + plot_w * (t - t0) / (t1 - t0); };
    const auto y = [&](double v) { return bottom - (bottom - top - 20) * (v - lo) / (hi - lo); };
    out << "<text x=\"" << kLeft << "\" y=\"" << top + 12 << "\">" << escape(panel.title) << " ["
        << escape(panel.unit) << "]</text>\n";
    out << "<rect x=\"" << kLeft << "\" y=\"" << top + 20 << "\" width=\"" << plot_w << "\" height=\""
        << bottom - top - 20 << "\" fill=\"none\" stroke=\"#888\"/>\n";
    for (int k = 0; k <= 4; ++k) {  // value ticks
      const double v = lo + (hi - lo) * k / 4;
      std::ostringstream label;
      label.precision(3);
      label << v;
      out << "<text x=\"" << kLeft - 6 << "\" y=\"" << y(v) + 4 << "\" text-anchor=\"end\">" << label.str()
          << "</text>\n";
    }
    if (lo < 0 && hi > 0) {
      out << "<line x1=\"" << kLeft << "\" x2=\"" << kLeft + plot_w << "\" y1=\"" << y(0) << "\" y2=\"" << y(0)
          << "\" stroke=\"#bbb\" stroke-dasharray=\"4 3\"/>\n";
    }
    for (int k = 0; k <= 6; ++k) {  // time ticks
      const double t = t0 + (t1 - t0) * k / 6;
      std::ostringstream label;
      label.precision(3);
      label << t;
      out << "<text x=\"" << x(t) << "\" y=\"" << bottom + 16 << "\" text-anchor=\"middle\">" << label.str()
          << " s</text>\n";
    }
    for (std::size_t i = 0; i < panel.series.size(); ++i) {
      const PlotSeries& s = panel.series[i];
      out << "<polyline fill=\"none\" stroke=\"" << s.colour << "\" stroke-width=\"1.5\" points=\"";
      for (std::size_t k = 0; k < time.size() && k < s.values.size(); ++k) {
        if (std::isfinite(s.values[k])) out << x(time[k]) << ',' << y(s.values[k]) << ' ';
      }
      out << "\"/>\n<text x=\"" << kLeft + plot_w + 10 << "\" y=\"" << top + 36 + 16 * i << "\" fill=\"" << s.colour
          << "\">" << escape(s.label) << "</text>\n";
    }
  }
  out << "</svg>\n";
}

}  // namespace craneassist::sim
