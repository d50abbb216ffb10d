// Bag-of-words vectors and the inverted index that finds the stored keyframes looking most like a
// query (DBoW2's TF-IDF weighting and L1 score). Payload "bow-v1" (core::KeyframeData::bow): the
// word of each of a keyframe's features, tagged with the vocabulary's id, so an index loads from
// the store without re-extracting or re-quantising anything.
#ifndef EXO_PIPELINE_PLACE_PLACE_DATABASE_H_
#define EXO_PIPELINE_PLACE_PLACE_DATABASE_H_

#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"
#include "pipeline/place/vocabulary.h"

namespace exo::pipeline::place {

// Sparse TF-IDF vector, L1-normalised, sorted by word.
struct BowVector {
  std::vector<uint32_t> words;
  std::vector<float> weights;
  bool empty() const { return words.empty(); }
};

// The vector of an image whose features quantise to `feature_words`.
BowVector MakeBowVector(const Vocabulary& vocabulary, const std::vector<uint32_t>& feature_words);
// DBoW2's L1 score 1 - |a - b|_1 / 2 in [0, 1]; 1 for equal vectors, 0 for disjoint ones.
double BowScore(const BowVector& a, const BowVector& b);

inline constexpr char kBowCodec[] = "bow-v1";
// Little-endian u64 vocabulary id, u32 count, count x u32 word.
core::Blob EncodeWords(const Vocabulary& vocabulary, const std::vector<uint32_t>& feature_words);
// FailedPrecondition when the payload was made with another vocabulary (the caller re-quantises
// the descriptors); DataLoss when it is damaged or names a word the vocabulary does not have.
StatusOr<std::vector<uint32_t>> DecodeWords(const core::Blob& blob, const Vocabulary& vocabulary);

class PlaceDatabase {
 public:
  struct Candidate {
    size_t entry = 0;
    double score = 0.0;
  };

  // Adds an image's vector; returns its entry number (0, 1, ...).
  size_t Add(const BowVector& bow);
  size_t size() const { return size_; }

  // The `max_results` entries with the highest score (> 0), best first, among those `accept`
  // lets through (all when empty). Cost: the postings of the query's words, not the database size.
  std::vector<Candidate> Query(const BowVector& query, size_t max_results,
                               const std::function<bool(size_t)>& accept = {}) const;

 private:
  struct Posting {
    uint32_t entry;
    float weight;
  };
  std::vector<std::vector<Posting>> inverted_;  // By word.
  size_t size_ = 0;
};

}  // namespace exo::pipeline::place

#endif  // EXO_PIPELINE_PLACE_PLACE_DATABASE_H_
