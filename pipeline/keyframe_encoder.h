// Encodes a keyframe's images for storage: colour as JPEG; depth at half resolution, quantised in
// steps of the sensor's depth noise ("depth-vst16"), or as lossless 16-bit PNG.
//
// "depth-vst16" (variance-stabilised depth): a 40-byte header, then a 16-bit PNG of indices.
// Depth noise grows with range, sigma(z) = a + b z^2 (sequence.h DepthNoise), so the transform
// g(z) = integral dz / sigma(z) = atan(z sqrt(b / a)) / sqrt(a b) has unit noise at every range;
// the stored index is n = round(g(z) / step) + 1 (0 = no depth), step in sigmas. Neighbouring
// pixels then differ by a few indices whatever their range, which deflate packs in ~4.5 bits per
// pixel where raw depth units take 7-9 (BENCHMARKS.md "Map store": 32 against 52 KB at 320x180
// for the same step). Header, little-endian: "EXVD", uint32 version 1, float64 a [m], b [1/m],
// step [sigmas], depth_scale_m [m per unit of the decoded image]; a is at least depth_scale_m.
#ifndef EXO_PIPELINE_KEYFRAME_ENCODER_H_
#define EXO_PIPELINE_KEYFRAME_ENCODER_H_

#include <string>

#include "core/map_sink.h"
#include "core/rgbd_frame.h"
#include "core/status.h"

namespace exo::pipeline {

struct DepthNoise;  // pipeline/dataset/sequence.h

struct ImageEncoderOptions {
  // 1..100. Default: 75 (24 KB for a simulated 640x360 frame against 45 KB at 90). Features for
  // place recognition are extracted from the live frame, not from the stored JPEG.
  int jpeg_quality = 75;
  int png_compression = 3;  // 0..9; 3 is zlib's speed/size knee for depth.
  // Stored depth is this many times smaller per side: 1 or 2. Default 2: each 2x2 block becomes
  // the mean of its valid pixels near its nearest one (within 3 sigma + 3% of the depth: no
  // averaging across an edge), which also halves the noise. Depth pixel (i, j) covers colour pixels
  // (2i..2i+1, 2j..2j+1).
  int depth_downsample = 2;
  // Quantisation step of stored depth in units of the sensor's noise sigma(z); 0 = lossless
  // "png16". Default 0.5: the rounding error (rms step / sqrt(12)) is sigma / 6.9.
  double depth_step_sigmas = 0.5;
  Status Validate() const;
};

// Colour image (CV_8UC3 BGR or CV_8UC1) -> codec "jpeg".
StatusOr<core::EncodedImage> EncodeColorJpeg(const cv::Mat& color,
                                             const ImageEncoderOptions& options);
// Depth image (CV_16UC1) -> codec "png16", as it is (no downsampling or quantisation).
StatusOr<core::EncodedImage> EncodeDepthPng16(const cv::Mat& depth,
                                              const ImageEncoderOptions& options);

// A keyframe's depth (CV_16UC1 in units of depth_scale_m, 0 = invalid) as the options say:
// downsampled, then "depth-vst16" with the sensor's noise model, or "png16" when the step is 0
// or the noise model cannot index the range in 16 bits.
StatusOr<core::EncodedImage> EncodeKeyframeDepth(const cv::Mat& depth, double depth_scale_m,
                                                 const DepthNoise& noise,
                                                 const ImageEncoderOptions& options);

// Decodes "jpeg" to CV_8UC3 BGR, "png16" and "depth-vst16" to CV_16UC1 (depth in the units the
// image was encoded in); fails on corrupt bytes or a codec mismatch (e.g. an 8-bit PNG labelled
// png16).
StatusOr<cv::Mat> DecodeImage(const core::EncodedImage& image);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_KEYFRAME_ENCODER_H_
