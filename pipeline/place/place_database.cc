#include "pipeline/place/place_database.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

namespace exo::pipeline::place {

BowVector MakeBowVector(const Vocabulary& vocabulary, const std::vector<uint32_t>& feature_words) {
  BowVector bow;
  if (feature_words.empty()) return bow;
  std::vector<uint32_t> sorted = feature_words;
  std::sort(sorted.begin(), sorted.end());
  double total = 0.0;
  for (size_t i = 0; i < sorted.size();) {
    size_t j = i;
    while (j < sorted.size() && sorted[j] == sorted[i]) ++j;
    const float w = static_cast<float>(j - i) * vocabulary.Idf(sorted[i]);
    if (w > 0.0f) {
      bow.words.push_back(sorted[i]);
      bow.weights.push_back(w);
      total += w;
    }
    i = j;
  }
  if (total <= 0.0) return BowVector{};
  for (float& w : bow.weights) w = static_cast<float>(w / total);
  return bow;
}

double BowScore(const BowVector& a, const BowVector& b) {
  // For L1-normalised vectors, 1 - |a - b|/2 = sum over common words of
  // (|a_i| + |b_i| - |a_i - b_i|) / 2 = sum of min(a_i, b_i).
  double score = 0.0;
  size_t i = 0, j = 0;
  while (i < a.words.size() && j < b.words.size()) {
    if (a.words[i] < b.words[j]) {
      ++i;
    } else if (b.words[j] < a.words[i]) {
      ++j;
    } else {
      score += std::min(a.weights[i], b.weights[j]);
      ++i;
      ++j;
    }
  }
  return score;
}

core::Blob EncodeWords(const Vocabulary& vocabulary, const std::vector<uint32_t>& feature_words) {
  core::Blob blob;
  blob.codec = kBowCodec;
  const uint64_t id = vocabulary.id();
  const uint32_t n = static_cast<uint32_t>(feature_words.size());
  blob.bytes.resize(12 + 4 * static_cast<size_t>(n));
  std::memcpy(blob.bytes.data(), &id, 8);
  std::memcpy(blob.bytes.data() + 8, &n, 4);
  if (n > 0) std::memcpy(blob.bytes.data() + 12, feature_words.data(), 4 * static_cast<size_t>(n));
  return blob;
}

StatusOr<std::vector<uint32_t>> DecodeWords(const core::Blob& blob, const Vocabulary& vocabulary) {
  if (blob.codec != kBowCodec) {
    return DataLossError("bow: codec '" + blob.codec + "' is not " + kBowCodec);
  }
  if (blob.bytes.size() < 12) return DataLossError("bow: payload shorter than its header");
  uint64_t id = 0;
  uint32_t n = 0;
  std::memcpy(&id, blob.bytes.data(), 8);
  std::memcpy(&n, blob.bytes.data() + 8, 4);
  if ((blob.bytes.size() - 12) % 4 != 0 || (blob.bytes.size() - 12) / 4 != n) {
    return DataLossError("bow: payload of " + std::to_string(blob.bytes.size()) +
                         " bytes does not hold " + std::to_string(n) + " words");
  }
  if (id != vocabulary.id()) {
    return FailedPreconditionError("bow: words of another vocabulary");
  }
  std::vector<uint32_t> words(n);
  if (n > 0) std::memcpy(words.data(), blob.bytes.data() + 12, 4 * static_cast<size_t>(n));
  for (uint32_t w : words) {
    if (w >= vocabulary.word_count()) {
      return DataLossError("bow: word " + std::to_string(w) + " is not in the vocabulary");
    }
  }
  return words;
}

size_t PlaceDatabase::Add(const BowVector& bow) {
  const uint32_t entry = static_cast<uint32_t>(size_++);
  for (size_t i = 0; i < bow.words.size(); ++i) {
    if (bow.words[i] >= inverted_.size()) inverted_.resize(bow.words[i] + 1);
    inverted_[bow.words[i]].push_back({entry, bow.weights[i]});
  }
  return entry;
}

std::vector<PlaceDatabase::Candidate> PlaceDatabase::Query(
    const BowVector& query, size_t max_results, const std::function<bool(size_t)>& accept) const {
  std::vector<float> scores(size_, 0.0f);
  for (size_t i = 0; i < query.words.size(); ++i) {
    if (query.words[i] >= inverted_.size()) continue;
    const float q = query.weights[i];
    for (const Posting& p : inverted_[query.words[i]]) scores[p.entry] += std::min(q, p.weight);
  }
  std::vector<Candidate> candidates;
  for (size_t e = 0; e < size_; ++e) {
    if (scores[e] > 0.0f && (!accept || accept(e))) candidates.push_back({e, scores[e]});
  }
  const size_t keep = std::min(max_results, candidates.size());
  std::partial_sort(candidates.begin(), candidates.begin() + static_cast<std::ptrdiff_t>(keep),
                    candidates.end(), [](const Candidate& a, const Candidate& b) {
                      return a.score > b.score || (a.score == b.score && a.entry < b.entry);
                    });
  candidates.resize(keep);
  return candidates;
}

}  // namespace exo::pipeline::place
