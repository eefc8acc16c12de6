#include "core/smooth/elastic.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/mesh/hex_topology.h"

namespace hex::smooth {
namespace {

using V3 = std::array<double, 3>;

constexpr double kInf = std::numeric_limits<double>::infinity();
/// L-BFGS history length.
constexpr int kHistory = 8;

V3 Sub3(const V3& a, const V3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
V3 Cross3(const V3& a, const V3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Dot3(const V3& a, const V3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double Chi(double eps, double d) { return 0.5 * (d + std::sqrt(eps * eps + d * d)); }

/** The region: hexes with a movable node, their reference sizes, and the variables. */
struct Region {
  const std::vector<double>* pos = nullptr;
  const std::vector<uint32_t>* hexes = nullptr;
  std::vector<uint32_t> hex;     ///< active hex ids
  std::vector<double> size;      ///< per active hex: mean edge length of the input
  std::vector<int32_t> var;      ///< #N: variable index or -1
  std::vector<uint32_t> node;    ///< per variable: node id
  std::vector<double> vsize;     ///< per variable: mean size of its active hexes
  std::vector<Anchor> anchor;    ///< per variable
  double mean_size = 0;          ///< mean of vsize: the scale of a first step
  double theta = 1e-3, weight = 100, slide = 1e-3;
};

/** Builds the region; false when it is empty. */
bool BuildRegion(const std::vector<double>& pos, const std::vector<uint32_t>& hexes,
                 const std::vector<uint8_t>& movable, const std::vector<Anchor>& anchors,
                 const ElasticOptions& o, Region* r) {
  r->pos = &pos;
  r->hexes = &hexes;
  r->theta = o.theta, r->weight = o.anchor_weight, r->slide = o.slide;
  const std::size_t n = pos.size() / 3, nh = hexes.size() / 8;
  r->var.assign(n, -1);
  std::vector<double> vsum(n, 0);
  std::vector<int> vcount(n, 0);
  for (uint32_t h = 0; h < nh; ++h) {
    const uint32_t* c = &hexes[8 * h];
    bool any = false, repeated = false;
    for (int i = 0; i < 8; ++i) {
      any = any || (c[i] < n && movable[c[i]]);
      for (int j = 0; j < i; ++j) repeated = repeated || c[i] == c[j];
    }
    if (!any || repeated) continue;
    double l = 0;
    for (const auto& e : mesh::kHexEdges) {
      const V3 a{pos[3 * c[e[0]]], pos[3 * c[e[0]] + 1], pos[3 * c[e[0]] + 2]};
      const V3 b{pos[3 * c[e[1]]], pos[3 * c[e[1]] + 1], pos[3 * c[e[1]] + 2]};
      const V3 d = Sub3(b, a);
      l += std::sqrt(Dot3(d, d));
    }
    l /= 12;
    if (!(l > 0)) continue;
    r->hex.push_back(h);
    r->size.push_back(l);
    for (int i = 0; i < 8; ++i) vsum[c[i]] += l, ++vcount[c[i]];
  }
  for (uint32_t v = 0; v < n; ++v) {
    if (!movable[v] || vcount[v] == 0) continue;
    r->var[v] = static_cast<int32_t>(r->node.size());
    r->node.push_back(v);
    r->vsize.push_back(vsum[v] / vcount[v]);
    r->anchor.push_back(anchors.empty() ? Anchor{} : anchors[v]);
  }
  for (double sz : r->vsize) r->mean_size += sz;
  if (!r->node.empty()) r->mean_size /= static_cast<double>(r->node.size());
  return !r->node.empty();
}

/** Position of node v: from the variables x when it is one. */
V3 At(const Region& r, const std::vector<double>& x, uint32_t v) {
  const int32_t k = r.var[v];
  if (k >= 0) return {x[3 * k], x[3 * k + 1], x[3 * k + 2]};
  const std::vector<double>& p = *r.pos;
  return {p[3 * v], p[3 * v + 1], p[3 * v + 2]};
}

/** Smallest normalised corner determinant over the region's hexes, and how many are <= 0. */
double MinDet(const Region& r, const std::vector<double>& x, std::size_t* inverted) {
  double m = kInf;
  *inverted = 0;
  for (std::size_t k = 0; k < r.hex.size(); ++k) {
    const uint32_t* c = &(*r.hexes)[8 * r.hex[k]];
    const double s3 = r.size[k] * r.size[k] * r.size[k];
    V3 p[8];
    for (int i = 0; i < 8; ++i) p[i] = At(r, x, c[i]);
    for (int i = 0; i < 8; ++i) {
      const int* nb = mesh::kCornerNeighbors[i];
      const double d = Dot3(Sub3(p[nb[0]], p[i]), Cross3(Sub3(p[nb[1]], p[i]), Sub3(p[nb[2]], p[i]))) / s3;
      m = std::min(m, d);
      if (d <= 0) ++*inverted;
    }
  }
  return m;
}

/** Anchor penalty of variable k at y, and its gradient (added into g). */
double AnchorTerm(const Region& r, std::size_t k, const V3& y, double* g) {
  const Anchor& a = r.anchor[k];
  if (a.kind == Anchor::kNone) return 0;
  const V3 d = Sub3(y, a.p);
  const double w = r.weight / (r.vsize[k] * r.vsize[k]);
  // Split d into its part along a.d and the rest.
  const double t = a.kind == Anchor::kPoint ? 0 : Dot3(d, a.d);
  const V3 along{t * a.d[0], t * a.d[1], t * a.d[2]};
  const V3 rest = Sub3(d, along);
  // Plane: along is the normal part (held), rest slides. Line: along slides, rest is held.
  const double wa = a.kind == Anchor::kPlane ? w : w * r.slide;
  const double wr = a.kind == Anchor::kPlane ? w * r.slide : w;
  if (g)
    for (int i = 0; i < 3; ++i) g[i] += 2 * (wa * along[i] + wr * rest[i]);
  return wa * Dot3(along, along) + wr * Dot3(rest, rest);
}

/** Energy at x (and its gradient into g, #3 x variables, when non-null). */
double Energy(const Region& r, const std::vector<double>& x, double eps, std::vector<double>* g) {
  if (g) std::fill(g->begin(), g->end(), 0.0);
  double e = 0;
  const double th = r.theta;
  for (std::size_t k = 0; k < r.hex.size(); ++k) {
    const uint32_t* c = &(*r.hexes)[8 * r.hex[k]];
    const double inv_s = 1.0 / r.size[k];
    V3 p[8];
    for (int i = 0; i < 8; ++i) p[i] = At(r, x, c[i]);
    for (int i = 0; i < 8; ++i) {
      const int* nb = mesh::kCornerNeighbors[i];
      V3 col[3];
      for (int j = 0; j < 3; ++j) {
        const V3 d = Sub3(p[nb[j]], p[i]);
        col[j] = {d[0] * inv_s, d[1] * inv_s, d[2] * inv_s};
      }
      const V3 cof[3] = {Cross3(col[1], col[2]), Cross3(col[2], col[0]), Cross3(col[0], col[1])};
      const double det = Dot3(col[0], cof[0]);
      const double tr = Dot3(col[0], col[0]) + Dot3(col[1], col[1]) + Dot3(col[2], col[2]);
      const double root = std::sqrt(eps * eps + det * det);
      const double chi = 0.5 * (det + root);
      const double dchi = 0.5 * (1 + det / root);
      const double q = std::sqrt(tr / 3);
      const double a = q * q * q;  // (tr / 3)^(3/2)
      e += ((1 - th) * a + th * (det * det + 1)) / chi;
      if (!g) continue;
      // d/dcol_j: (1-th) [q col_j / chi - a dchi cof_j / chi^2] + th [2 det / chi - (det^2+1) dchi / chi^2] cof_j
      const double c_col = (1 - th) * q / chi;
      const double c_cof = -(1 - th) * a * dchi / (chi * chi) + th * (2 * det / chi - (det * det + 1) * dchi / (chi * chi));
      const int32_t vc = r.var[c[i]];
      for (int j = 0; j < 3; ++j) {
        V3 gj;
        for (int t = 0; t < 3; ++t) gj[t] = (c_col * col[j][t] + c_cof * cof[j][t]) * inv_s;
        const int32_t vn = r.var[c[nb[j]]];
        for (int t = 0; t < 3; ++t) {
          if (vn >= 0) (*g)[3 * vn + t] += gj[t];
          if (vc >= 0) (*g)[3 * vc + t] -= gj[t];
        }
      }
    }
  }
  for (std::size_t k = 0; k < r.node.size(); ++k) {
    const V3 y{x[3 * k], x[3 * k + 1], x[3 * k + 2]};
    e += AnchorTerm(r, k, y, g ? &(*g)[3 * k] : nullptr);
  }
  return e;
}

double DotN(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

/** d = -g scaled so that its largest entry is 5 % of a mean cell (a first or restarted
 *  step); false when g is 0. */
bool SteepestStep(const std::vector<double>& g, double mean_size, std::vector<double>* d) {
  double gmax = 0;
  for (double v : g) gmax = std::max(gmax, std::fabs(v));
  if (!(gmax > 0)) return false;
  const double scale = 0.05 * mean_size / gmax;
  for (std::size_t i = 0; i < g.size(); ++i) (*d)[i] = -g[i] * scale;
  return true;
}

/** L-BFGS on the energy at fixed eps from x (updated in place), at most `iters` iterations
 *  with a backtracking (Armijo) line search. Returns the iterations run. */
int Minimise(const Region& r, double eps, int iters, std::vector<double>* x) {
  const std::size_t n = x->size();
  std::vector<double> g(n), g_new(n), d(n), x_new(n);
  std::vector<std::vector<double>> s_hist, y_hist;
  std::vector<double> rho_hist;
  double e = Energy(r, *x, eps, &g);
  int it = 0;
  for (; it < iters; ++it) {
    // Two-loop recursion.
    for (std::size_t i = 0; i < n; ++i) d[i] = -g[i];
    const int m = static_cast<int>(s_hist.size());
    std::vector<double> alpha(m);
    for (int k = m - 1; k >= 0; --k) {
      alpha[k] = rho_hist[k] * DotN(s_hist[k], d);
      for (std::size_t i = 0; i < n; ++i) d[i] -= alpha[k] * y_hist[k][i];
    }
    if (m > 0) {
      const double gamma = DotN(s_hist[m - 1], y_hist[m - 1]) / DotN(y_hist[m - 1], y_hist[m - 1]);
      for (double& v : d) v *= gamma;
    } else if (!SteepestStep(g, r.mean_size, &d)) {  // the first step
      break;
    }
    for (int k = 0; k < m; ++k) {
      const double b = rho_hist[k] * DotN(y_hist[k], d);
      for (std::size_t i = 0; i < n; ++i) d[i] += s_hist[k][i] * (alpha[k] - b);
    }
    double slope = DotN(g, d);
    if (!(slope < 0)) {  // not a descent direction: restart from the gradient
      s_hist.clear(), y_hist.clear(), rho_hist.clear();
      if (!SteepestStep(g, r.mean_size, &d)) break;
      slope = DotN(g, d);
    }
    double t = 1, e_new = kInf;
    bool ok = false;
    for (int k = 0; k < 30; ++k, t *= 0.5) {
      for (std::size_t i = 0; i < n; ++i) x_new[i] = (*x)[i] + t * d[i];
      e_new = Energy(r, x_new, eps, &g_new);  // with the gradient: the first trial is usually taken
      if (std::isfinite(e_new) && e_new <= e + 1e-4 * t * slope) {
        ok = true;
        break;
      }
    }
    if (!ok) break;
    std::vector<double> s(n), y(n);
    for (std::size_t i = 0; i < n; ++i) s[i] = x_new[i] - (*x)[i], y[i] = g_new[i] - g[i];
    const double sy = DotN(s, y);
    if (sy > 1e-300) {
      if (static_cast<int>(s_hist.size()) == kHistory) {
        s_hist.erase(s_hist.begin()), y_hist.erase(y_hist.begin()), rho_hist.erase(rho_hist.begin());
      }
      s_hist.push_back(std::move(s)), y_hist.push_back(std::move(y)), rho_hist.push_back(1 / sy);
    }
    const double de = e - e_new;
    x->swap(x_new);
    g.swap(g_new);
    e = e_new;
    if (de <= 1e-9 * std::fabs(e)) {
      ++it;
      break;
    }
  }
  return it;
}

}  // namespace

ElasticResult UntangleElastic(const std::vector<double>& positions, const std::vector<uint32_t>& hexes,
                              const std::vector<uint8_t>& movable, const std::vector<Anchor>& anchors,
                              const ElasticOptions& o) {
  ElasticResult out;
  out.positions = positions;
  if (movable.size() * 3 != positions.size() || (!anchors.empty() && anchors.size() != movable.size()))
    return out;
  Region r;
  if (!BuildRegion(positions, hexes, movable, anchors, o, &r)) return out;
  out.region_hexes = r.hex.size();
  out.region_nodes = r.node.size();
  std::vector<double> x(3 * r.node.size());
  for (std::size_t k = 0; k < r.node.size(); ++k)
    for (int a = 0; a < 3; ++a) x[3 * k + a] = positions[3 * r.node[k] + a];
  double det_min = MinDet(r, x, &out.inverted_before);
  out.min_det_before = det_min;
  double eps = det_min > 0 ? 1e-10 : std::sqrt(1e-12 + 0.04 * det_min * det_min);
  for (int outer = 0; outer < o.outer; ++outer) {
    const double e_prev = Energy(r, x, eps, nullptr);
    out.iterations += Minimise(r, eps, o.inner, &x);
    ++out.outer;
    const double e = Energy(r, x, eps, nullptr);
    const double sigma = std::max(1 - e / e_prev, o.sigma_floor);
    std::size_t inverted = 0;
    det_min = MinDet(r, x, &inverted);
    const double mu = (1 - sigma) * Chi(eps, det_min);
    eps = det_min < mu ? 2 * std::sqrt(mu * (mu - det_min)) : 1e-10;
    if (inverted == 0 && std::fabs(e_prev - e) <= 1e-3 * std::fabs(e)) break;
  }
  out.min_det_after = MinDet(r, x, &out.inverted_after);
  for (std::size_t k = 0; k < r.node.size(); ++k)
    for (int a = 0; a < 3; ++a) out.positions[3 * r.node[k] + a] = x[3 * k + a];
  return out;
}

}  // namespace hex::smooth
