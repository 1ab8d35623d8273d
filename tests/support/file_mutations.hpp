// Damaged copies of a valid text file, the kinds a disk, a transfer or a hand edit produce:
// truncated, a byte changed, a line deleted, repeated or swapped with the next, a number replaced
// (nan, inf, -1, 0, 1e308, a huge integer, a word, nothing), a bracket, brace or quote removed.
// Deterministic for a seed, so a failing mutation is reproduced by its index.
//
// check_every_mutation() writes each copy to a file and hands it to a loader: the loader must
// either accept it or throw a std::exception whose message names the file; any other exception
// fails the test, and a crash ends it. Tests then assert that enough copies were refused, so that
// a loader which ignores its input cannot pass. PTZ_SHOW_ACCEPTED_MUTATIONS=1 prints what each
// accepted copy changed.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace ptz::test {

inline std::string read_text_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// A fresh, empty folder <system temp>/ptz_mutation_<name>_<pid> for a test's damaged copies.
inline std::filesystem::path fresh_mutation_dir(const std::string& name) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("ptz_mutation_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::string::size_type start = 0;
  while (start < text.size()) {
    const auto end = text.find('\n', start);
    if (end == std::string::npos) {
      lines.push_back(text.substr(start));
      break;
    }
    lines.push_back(text.substr(start, end - start + 1));
    start = end + 1;
  }
  return lines;
}

inline std::string join_lines(const std::vector<std::string>& lines) {
  std::string out;
  for (const auto& l : lines) out += l;
  return out;
}

// Start and length of every number in `text` (digits with an optional sign, point, exponent).
inline std::vector<std::pair<size_t, size_t>> number_spans(const std::string& text) {
  std::vector<std::pair<size_t, size_t>> spans;
  size_t i = 0;
  while (i < text.size()) {
    const bool starts = std::isdigit(static_cast<unsigned char>(text[i])) &&
                        (i == 0 || !std::isalnum(static_cast<unsigned char>(text[i - 1])));
    if (!starts) {
      ++i;
      continue;
    }
    size_t b = i;
    if (b > 0 && text[b - 1] == '-') --b;
    size_t e = i;
    while (e < text.size() &&
           (std::isdigit(static_cast<unsigned char>(text[e])) || text[e] == '.' || text[e] == 'e' ||
            text[e] == 'E' ||
            ((text[e] == '-' || text[e] == '+') && (text[e - 1] == 'e' || text[e - 1] == 'E'))))
      ++e;
    spans.emplace_back(b, e - b);
    i = e;
  }
  return spans;
}

// One damaged copy of `text` of the given kind (0..6, see the file comment).
inline std::string mutate_once(const std::string& text, const std::vector<std::string>& lines,
                               const std::vector<std::pair<size_t, size_t>>& numbers, int kind,
                               std::mt19937_64& rng) {
  static const char* const kNumbers[] = {
      "nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "99999999999999999999", "x", ""};
  auto pick = [&](size_t n) { return static_cast<size_t>(rng() % std::max<size_t>(n, 1)); };
  std::string t = text;
  switch (kind) {
    case 0:  // truncated
      t.resize(pick(text.size()));
      break;
    case 1:  // one byte changed
      if (!t.empty()) t[pick(t.size())] = static_cast<char>(rng() % 256);
      break;
    case 2: {  // a line deleted
      auto l = lines;
      if (!l.empty()) l.erase(l.begin() + static_cast<std::ptrdiff_t>(pick(l.size())));
      t = join_lines(l);
      break;
    }
    case 3: {  // a line repeated, or swapped with the next
      auto l = lines;
      if (l.size() >= 2) {
        const size_t i = pick(l.size() - 1);
        if (rng() % 2) {
          std::swap(l[i], l[i + 1]);
        } else {
          l.insert(l.begin() + static_cast<std::ptrdiff_t>(i), l[i]);
        }
      }
      t = join_lines(l);
      break;
    }
    case 4:
    case 5:  // a number replaced (twice as often: numbers are most of a calibration)
      if (!numbers.empty()) {
        const auto [at, len] = numbers[pick(numbers.size())];
        t.replace(at, len, kNumbers[pick(std::size(kNumbers))]);
      }
      break;
    default: {  // a bracket, brace or quote removed
      std::vector<size_t> at;
      for (size_t i = 0; i < t.size(); ++i)
        if (std::string_view("[]{}\"").find(t[i]) != std::string_view::npos) at.push_back(i);
      if (!at.empty()) t.erase(at[pick(at.size())], 1);
      break;
    }
  }
  return t;
}

inline std::vector<std::string> mutations_of(const std::string& text, int count,
                                             std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const std::vector<std::string> lines = split_lines(text);
  const auto numbers = number_spans(text);
  std::vector<std::string> out;
  for (int m = 0; m < count; ++m) {
    std::string t = text;
    // A copy equal to the original (a byte set to itself, two equal lines swapped) is drawn again.
    for (int attempt = 0; attempt < 16 && t == text; ++attempt) {
      t = mutate_once(text, lines, numbers, m % 7, rng);
    }
    out.push_back(std::move(t));
  }
  return out;
}

// The first line where `b` differs from `a`, both versions (for reading what a loader accepted).
inline std::string first_difference(const std::string& a, const std::string& b) {
  const auto la = split_lines(a), lb = split_lines(b);
  for (size_t i = 0; i < std::max(la.size(), lb.size()); ++i) {
    const std::string x = i < la.size() ? la[i] : "", y = i < lb.size() ? lb[i] : "";
    if (x != y) {
      return "line " + std::to_string(i + 1) + ": '" + x.substr(0, x.find('\n')) + "' -> '" +
             y.substr(0, y.find('\n')) + "'";
    }
  }
  return "no difference";
}

struct MutationOutcome {
  int accepted = 0;
  int refused = 0;
};

// Writes mutation i of `valid` to dir/name_i<ext> and calls load(path).
inline MutationOutcome check_every_mutation(const std::string& valid, int count, std::uint64_t seed,
                                            const std::filesystem::path& dir,
                                            const std::string& name, const std::string& ext,
                                            const std::function<void(const std::string&)>& load) {
  MutationOutcome outcome;
  const std::vector<std::string> copies = mutations_of(valid, count, seed);
  for (size_t i = 0; i < copies.size(); ++i) {
    const std::filesystem::path file = dir / (name + "_" + std::to_string(i) + ext);
    std::ofstream(file, std::ios::binary) << copies[i];
    try {
      load(file.string());
      ++outcome.accepted;
      if (std::getenv("PTZ_SHOW_ACCEPTED_MUTATIONS") != nullptr) {
        std::printf("accepted %s: %s\n", file.filename().string().c_str(),
                    first_difference(valid, copies[i]).c_str());
      }
    } catch (const std::exception& e) {
      ++outcome.refused;
      const std::string what = e.what();
      EXPECT_NE(what.find(file.filename().string()), std::string::npos)
          << "mutation " << i << ": the message does not name the file: " << what;
    } catch (...) {
      ADD_FAILURE() << "mutation " << i << " of " << name << ": not a std::exception";
    }
  }
  std::printf("[ mutated  ] %s: %d copies, %d accepted, %d refused\n", name.c_str(), count,
              outcome.accepted, outcome.refused);
  return outcome;
}

}  // namespace ptz::test
