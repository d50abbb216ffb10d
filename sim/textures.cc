#include "sim/textures.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <vector>

namespace exo::sim {
namespace {

constexpr int kNoiseOctaves = 4;

constexpr uint32_t kHashX = 0x8da6b343u, kHashY = 0xd8163841u;

// Finaliser of the lattice hash: one multiply between xor-shifts mixes the linear combination
// of the lattice coordinates enough for the top 24 bits that Unit() keeps.
inline uint32_t Finalise(uint32_t h) {
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  return h;
}

// Integer hash of a lattice point (full lowbias32 finaliser over a linear mix).
inline uint32_t Hash(uint32_t seed, int32_t x, int32_t y) {
  uint32_t h =
      seed * 0x27d4eb2du + static_cast<uint32_t>(x) * kHashX + static_cast<uint32_t>(y) * kHashY;
  h = Finalise(h);
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return h;
}

inline uint32_t Mix(uint32_t h) { return Hash(h, 0x1234567, 0x7654321); }

// Uniform in [0, 1) from the top 24 bits.
inline float Unit(uint32_t h) { return static_cast<float>(h >> 8) * (1.0f / 16777216.0f); }

// Successive uniforms from one hash: a PCG-RXS-M-XS step per draw.
inline float Next(uint32_t* state) {
  *state = *state * 747796405u + 2891336453u;
  const uint32_t word = ((*state >> ((*state >> 28) + 4)) ^ *state) * 277803737u;
  return Unit((word >> 22) ^ word);
}

// floor() as an integer without a libm call; coordinates stay far inside int32.
inline int32_t FloorInt(double x) {
  const auto i = static_cast<int32_t>(x);
  return x < i ? i - 1 : i;
}

// Noise in [0, 1) mapped to [-1, 1]; fractal noise has a std of ~0.1, so the stretch makes a
// pattern of amplitude `contrast` actually span that much.
inline float Stretch(float n) { return std::clamp((n - 0.5f) * 6.0f, -1.0f, 1.0f); }

// log2 for level-of-detail choices: exact at powers of two, linear in between (error < 0.09),
// continuous and monotonic, without a libm call.
inline float FastLog2(float x) {
  const auto bits = std::bit_cast<uint32_t>(x);  // x = (1 + mantissa) * 2^exponent.
  const int exponent = static_cast<int>((bits >> 23) & 0xff) - 127;
  const float mantissa = static_cast<float>(bits & 0x7fffff) * (1.0f / 8388608.0f);
  return static_cast<float>(exponent) + mantissa;
}

inline Eigen::Vector3f Lerp(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float t) {
  return a + t * (b - a);
}

// Distance to the nearest cell edge [cell units] of a point with fractional cell coordinates.
inline double EdgeDistance(double fu, double fv) {
  return std::min(std::min(fu, 1.0 - fu), std::min(fv, 1.0 - fv));
}

// The values of the last lattice cell (i, j) that a run of lookups asked for, so that patterns
// compute per-cell values (hashes, draws) once per cell rather than once per pixel.
template <typename Value>
class CellCache {
 public:
  template <typename Compute>
  const Value& Get(int32_t i, int32_t j, const Compute& compute) {
    if (!valid_ || i != i_ || j != j_) {
      value_ = compute();
      i_ = i, j_ = j, valid_ = true;
    }
    return value_;
  }

 private:
  bool valid_ = false;
  int32_t i_ = 0, j_ = 0;
  Value value_{};
};

// Value noise on the unit lattice (see ValueNoise below; here inline for the patterns' loops).
[[gnu::always_inline]] inline float LatticeNoise(uint32_t seed, double x, double y) {
  const int32_t ix = FloorInt(x), iy = FloorInt(y);
  const auto tx = static_cast<float>(x - ix), ty = static_cast<float>(y - iy);
  const float sx = tx * tx * (3.0f - 2.0f * tx);
  const float sy = ty * ty * (3.0f - 2.0f * ty);
  // The four corners share the linear part of the hash.
  const uint32_t h =
      seed * 0x27d4eb2du + static_cast<uint32_t>(ix) * kHashX + static_cast<uint32_t>(iy) * kHashY;
  const float a = Unit(Finalise(h)), b = Unit(Finalise(h + kHashX));
  const float c = Unit(Finalise(h + kHashY)), d = Unit(Finalise(h + kHashX + kHashY));
  const float top = a + sx * (b - a);
  const float bottom = c + sx * (d - c);
  return top + sy * (bottom - top);
}

// Fractal value noise: octave o has lattice spacing 2^-o and amplitude 2^-(o+1), its own seed and
// a lattice shifted by 0.37 o (octaves do not share corners). Octaves beyond `detail` are at
// their mean (octave floor(detail) blended in by detail's fraction), and the sum is normalised to
// the amplitudes of `octaves` octaves. Every octave is hashed from unbounded integer lattice
// coordinates, so no pattern repeats: an earlier precomputed periodic table (8 lattice cells,
// sampled twice at incommensurate scales) made ceilings of different rooms shifted near-copies
// of each other, and the relocaliser matched places 2.9 and 5 m apart (BENCHMARKS.md, issue 7).
[[gnu::always_inline]] inline float DetailedNoise(uint32_t seed, double x, double y, int octaves,
                                                  double detail) {
  constexpr int kMaxOctaves = 4;
  const int n = std::clamp(octaves, 1, kMaxOctaves);
  const auto d = static_cast<float>(std::clamp(detail, 0.0, static_cast<double>(n)));
  float deviation = 0.0f, amplitude = 0.5f, frequency = 1.0f;
  for (int o = 0; o < n && d > static_cast<float>(o); ++o) {
    const float weight = std::min(1.0f, d - static_cast<float>(o));
    const double shift = 0.37 * o;
    const float value = LatticeNoise(seed + 0x9e3779b9u * static_cast<uint32_t>(o),
                                     x * frequency + shift, y * frequency + shift);
    deviation += weight * amplitude * (value - 0.5f);
    amplitude *= 0.5f;
    frequency *= 2.0f;
  }
  // Normalised to n octaves' amplitudes (1 - 2^-n), then scaled to the spread of the former table
  // noise (std 0.10 for 2 octaves, 0.084 for 4, measured), which the patterns' contrasts and
  // Stretch() were tuned for.
  const float gain = 0.62f / (1.0f - 1.0f / static_cast<float>(1 << n));
  return 0.5f + deviation * gain;
}

}  // namespace

// What every pattern needs of one lookup, with the divisions done once.
struct SurfacePattern::Lookup {
  Lookup(const SurfacePattern& pattern, double inv_footprint)
      : m(pattern),
        albedo(pattern.albedo_rgb_),
        contrast(pattern.contrast_),
        seed(pattern.seed_),
        s(pattern.scale_m_),
        inv_s(pattern.inv_scale_),
        inv_fp(inv_footprint > 0.0 ? inv_footprint : 1e30),
        lod(inv_footprint > 0.0 ? FastLog2(static_cast<float>(0.5 * s * inv_fp)) : 1e30f) {}

  // Octaves resolved of a noise whose base lattice spacing is 2^log2_k x scale: an octave
  // stays while its spacing is at least two footprints.
  float Detail(float log2_k, int octaves) const {
    return std::clamp(lod + log2_k + 1.0f, 0.0f, static_cast<float>(octaves));
  }
  // Fraction of the pixel footprint inside a region, from the signed distance to its edge
  // (positive inside): a box filter's coverage of a straight edge.
  float Coverage(double inside_m) const {
    return static_cast<float>(std::clamp(0.5 + inside_m * inv_fp, 0.0, 1.0));
  }
  // The face's own noise.
  [[gnu::always_inline]] float OwnNoise(double x, double y, int octaves, float log2_k) const {
    return DetailedNoise(seed, x, y, octaves, Detail(log2_k, octaves));
  }

  const SurfacePattern& m;
  const Eigen::Vector3f& albedo;
  float contrast;
  uint32_t seed;
  double s, inv_s;  // Pattern scale [m] and its inverse.
  double inv_fp;    // 1 / footprint [1/m]; huge for none.
  float lod;        // log2(scale / (2 footprint)).
};

namespace {

using Surface = SurfacePattern::Lookup;

Eigen::Vector3f Noise(const Surface& f, float contrast, double u, double v, int octaves) {
  const float n = f.OwnNoise(u * f.inv_s, v * f.inv_s, octaves, 0.0f);
  return f.albedo * (1.0f + contrast * Stretch(n));
}

// kNoise: the blobs above plus sharp-edged flecks (stucco, terrazzo, carpet fibres) about 1/8 of
// the scale across, dark and light: soft blobs alone give corner detectors little to find.
Eigen::Vector3f NoiseWithFlecks(const Surface& f, double u, double v) {
  const Eigen::Vector3f base = Noise(f, f.contrast, u, v, kNoiseOctaves);
  // Fleck noise on a lattice of scale / 4 (log2(0.25) = -2), offset from the blobs' lattice.
  const double spacing_m = 0.25 * f.s;
  const float n = f.OwnNoise(4.0 * u * f.inv_s + 13.7, 4.0 * v * f.inv_s + 5.3, 2, -2.0f);
  // The iso-lines n = 0.5 +- 0.17 are the flecks' edges, blended over one footprint (the noise
  // changes by about its range over one lattice spacing).
  const double edge_per_unit = spacing_m * f.inv_fp;
  const float dark = static_cast<float>(std::clamp(0.5 + (n - 0.67) * edge_per_unit, 0.0, 1.0));
  const float light = static_cast<float>(std::clamp(0.5 + (0.33 - n) * edge_per_unit, 0.0, 1.0));
  return base * (1.0f + f.contrast * (0.6f * light - 0.7f * dark));
}

// Per tile: a uniform for its shade.
using TileCells = CellCache<float>;

Eigen::Vector3f Tiles(const Surface& f, double u, double v, TileCells& tiles) {
  const double gu = u * f.inv_s, gv = v * f.inv_s;
  const int32_t iu = FloorInt(gu), iv = FloorInt(gv);
  const double grout_half_m = std::max(0.04 * f.s, 0.003);
  const float tile = f.Coverage(EdgeDistance(gu - iu, gv - iv) * f.s - grout_half_m);
  const Eigen::Vector3f grout = f.albedo * (1.0f - 0.8f * f.contrast);
  if (tile == 0.0f) return grout;
  const float unit = tiles.Get(iu, iv, [&] { return Unit(Hash(f.seed, iu, iv)); });
  const float shade = 1.0f + 0.7f * f.contrast * (2.0f * unit - 1.0f);
  // Speckle at 1/5 of the tile size: log2(0.2) = -2.32.
  const float speckle = Stretch(f.OwnNoise(5.0 * gu, 5.0 * gv, 2, -2.32f));
  const Eigen::Vector3f face = f.albedo * (shade * (1.0f + 0.25f * f.contrast * speckle));
  return Lerp(grout, face, tile);
}

// Per row of planks: a uniform for the stagger of its ends. Per plank: the draws for its shade,
// grain offset and knot.
struct PlankDraws {
  float unit;           // Shade and grain offset.
  bool knot;            // Most planks have one...
  float along, across;  // ...somewhere on them.
};
struct PlankCells {
  CellCache<float> rows;
  CellCache<PlankDraws> planks;
};

Eigen::Vector3f Planks(const Surface& f, double u, double v, PlankCells& cells) {
  const double width_m = f.s, length_m = 5.0 * f.s;
  const double gv = v * f.inv_s;
  const int32_t row = FloorInt(gv);
  const float stagger = cells.rows.Get(row, 0, [&] { return Unit(Hash(f.seed, row, 0x5eed)); });
  const double x = u + stagger * length_m;  // Staggered plank ends.
  const double gx = x * (0.2 * f.inv_s);
  const int32_t col = FloorInt(gx);
  const double seam_half_m = std::max(0.015 * width_m, 0.002);
  const double to_seam_m = std::min(std::min(gv - row, 1.0 - (gv - row)) * width_m,
                                    std::min(gx - col, 1.0 - (gx - col)) * length_m);
  const float plank = f.Coverage(to_seam_m - seam_half_m);
  const Eigen::Vector3f seam = f.albedo * (1.0f - 0.85f * f.contrast);
  if (plank == 0.0f) return seam;
  const PlankDraws& draws = cells.planks.Get(row, col, [&] {
    const uint32_t h = Hash(f.seed, row, col);
    uint32_t state = h;
    PlankDraws d;
    d.unit = Unit(h);
    d.knot = Next(&state) < 0.7f;
    d.along = Next(&state);
    d.across = Next(&state);
    return d;
  });
  const float shade = 1.0f + 0.6f * f.contrast * (2.0f * draws.unit - 1.0f);
  // Grain: noise 1.5 x scale along the plank, 0.06 x scale across (log2(0.06) = -4.06); its
  // detail is limited by the finer axis.
  const float grain =
      Stretch(f.OwnNoise(x * (f.inv_s / 1.5) + 64.0 * draws.unit, gv * (1.0 / 0.06), 3, -4.06f));
  Eigen::Vector3f wood = f.albedo * (shade * (1.0f + 0.7f * f.contrast * grain));
  // Most planks have a knot: a dark ellipse 0.3 x 0.14 of the width, somewhere along them.
  if (draws.knot) {
    const double along_m = (gx - col - (0.1 + 0.8 * draws.along)) * length_m;
    const double across_m = (gv - row - (0.3 + 0.4 * draws.across)) * width_m;
    const double a_m = 0.15 * width_m, b_m = 0.07 * width_m;
    // Signed distance to the ellipse, approximated through its normalised radius.
    const double r =
        std::sqrt((along_m * along_m) / (a_m * a_m) + (across_m * across_m) / (b_m * b_m));
    const float knot = f.Coverage((1.0 - r) * b_m);
    wood = Lerp(wood, f.albedo * (1.0f - 0.75f * f.contrast), knot);
  }
  return Lerp(seam, wood, plank);
}

// Per cell: the draws that place, size and colour its poster.
struct PosterDraws {
  float draws[11];
};
using PosterCells = CellCache<PosterDraws>;

Eigen::Vector3f Posters(const Surface& f, double u, double v, PosterCells& cells) {
  constexpr int kBackgroundOctaves = 4;
  const float background_contrast = 0.6f * f.contrast;
  // One candidate poster per cell of 2 x scale, placed and sized by the cell's hash.
  const double cell_m = 2.0 * f.s;
  const int32_t cu = FloorInt(0.5 * u * f.inv_s), cv = FloorInt(0.5 * v * f.inv_s);
  const PosterDraws& cell = cells.Get(cu, cv, [&] {
    uint32_t state = Hash(f.seed ^ 0xb0a5u, cu, cv);
    PosterDraws d;
    for (float& draw : d.draws) draw = Next(&state);
    return d;
  });
  const float* draws = cell.draws;
  if (draws[0] >= 0.7f) return Noise(f, background_contrast, u, v, kBackgroundOctaves);
  const double half_w = cell_m * (0.2 + 0.25 * draws[1]);
  const double half_h = cell_m * (0.2 + 0.25 * draws[2]);
  const double lu = u - cu * cell_m - (half_w + (cell_m - 2.0 * half_w) * draws[3]);
  const double lv = v - cv * cell_m - (half_h + (cell_m - 2.0 * half_h) * draws[4]);
  const double inside_m = std::min(half_w - std::abs(lu), half_h - std::abs(lv));
  const float poster = f.Coverage(inside_m);
  if (poster == 0.0f) return Noise(f, background_contrast, u, v, kBackgroundOctaves);
  const auto colour_from = [](const float* d) {
    return Eigen::Vector3f(0.05f + 0.9f * d[0], 0.05f + 0.9f * d[1], 0.05f + 0.9f * d[2]);
  };
  const Eigen::Vector3f frame = colour_from(draws + 5);
  const Eigen::Vector3f picture = colour_from(draws + 8);
  const double frame_m = 0.12 * std::min(half_w, half_h);
  const float inner = f.Coverage(inside_m - frame_m);
  Eigen::Vector3f colour = frame;
  if (inner > 0.0f) {
    // The picture: noise at 0.3 x scale (log2(0.3) = -1.74).
    const double k = f.inv_s / 0.3;
    const float n =
        f.OwnNoise(lu * k + 64.0 * draws[3], lv * k + 64.0 * draws[4], 2, -1.74f);  // Per poster.
    colour = Lerp(frame, picture * (1.0f + 0.8f * Stretch(n)), inner);
  }
  const float strength = std::min(1.0f, 0.4f + f.contrast);
  const Eigen::Vector3f shown = Lerp(f.albedo, colour, strength);
  if (poster == 1.0f) return shown;
  return Lerp(Noise(f, background_contrast, u, v, kBackgroundOctaves), shown, poster);
}

Eigen::Vector3f Checker(const Surface& f, double u, double v) {
  const double gu = u * f.inv_s, gv = v * f.inv_s;
  const int32_t iu = FloorInt(gu), iv = FloorInt(gv);
  const Eigen::Vector3f bright = f.albedo;
  const Eigen::Vector3f dark = f.albedo * (1.0f - f.contrast);
  const Eigen::Vector3f own = ((iu + iv) & 1) == 0 ? bright : dark;
  // Within half a footprint of an edge the pixel sees both squares: blend towards their mean.
  const double k = std::min(1.0, 2.0 * EdgeDistance(gu - iu, gv - iv) * f.s * f.inv_fp);
  return Lerp(0.5f * (bright + dark), own, static_cast<float>(k));
}

}  // namespace

float ValueNoise(uint32_t seed, double x, double y) { return LatticeNoise(seed, x, y); }

float FractalNoise(uint32_t seed, double x, double y, int octaves, double detail) {
  return DetailedNoise(Mix(seed), x, y, octaves, detail);
}

SurfacePattern::SurfacePattern(const Material& material, uint32_t face_seed)
    : albedo_rgb_(material.albedo_rgb),
      pattern_(material.pattern),
      contrast_(std::clamp(material.contrast, 0.0f, 1.0f)),
      seed_(Mix(material.seed * 0x9e3779b9u + face_seed * 0x85ebca6bu)),
      scale_m_(std::max(static_cast<double>(material.pattern_scale_m), 1e-3)),
      inv_scale_(1.0 / scale_m_) {}

Eigen::Vector3f SurfacePattern::Color(double u_m, double v_m, double footprint_m) const {
  return ColorWithInverseFootprint(u_m, v_m, footprint_m > 0.0 ? 1.0 / footprint_m : 0.0);
}

Eigen::Vector3f SurfacePattern::ColorWithInverseFootprint(double u_m, double v_m,
                                                          double inv_footprint) const {
  const SurfaceSample sample = {u_m, v_m, inv_footprint};
  Eigen::Vector3f color;
  Colors({&sample, 1}, &color);
  return color;
}

void SurfacePattern::Colors(std::span<const SurfaceSample> samples, Eigen::Vector3f* colors) const {
  // One pattern for the whole run; per-cell values carry over from one sample to the next.
  const auto each = [&](const auto& color_of) {
    for (size_t i = 0; i < samples.size(); ++i) {
      const SurfaceSample& sample = samples[i];
      colors[i] = color_of(Lookup(*this, sample.inv_footprint), sample.u_m, sample.v_m);
    }
  };
  switch (pattern_) {
    case Pattern::kNoise:
      return each([](const Surface& f, double u, double v) { return NoiseWithFlecks(f, u, v); });
    case Pattern::kTiles: {
      TileCells cells;
      return each([&](const Surface& f, double u, double v) { return Tiles(f, u, v, cells); });
    }
    case Pattern::kPlanks: {
      PlankCells cells;
      return each([&](const Surface& f, double u, double v) { return Planks(f, u, v, cells); });
    }
    case Pattern::kPosters: {
      PosterCells cells;
      return each([&](const Surface& f, double u, double v) { return Posters(f, u, v, cells); });
    }
    case Pattern::kChecker:
      return each([](const Surface& f, double u, double v) { return Checker(f, u, v); });
  }
  std::fill(colors, colors + samples.size(), albedo_rgb_);
}

Eigen::Vector3f SurfaceColor(const Material& material, double u_m, double v_m, uint32_t face_seed,
                             double footprint_m) {
  return SurfacePattern(material, face_seed).Color(u_m, v_m, footprint_m);
}

}  // namespace exo::sim
