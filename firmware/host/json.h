// json.h: just enough JSON to read protocol/vectors/*.json in the host tests.
#pragma once
#include <map>
#include <memory>
#include <string>
#include <vector>

struct Json {
  enum Kind { NUL, BOOL, NUM, STR, ARR, OBJ } kind = NUL;
  bool b = false;
  double num = 0;
  std::string str;
  std::vector<Json> arr;
  std::map<std::string, Json> obj;

  bool has(const std::string& k) const { return kind == OBJ && obj.count(k); }
  const Json& operator[](const std::string& k) const { return obj.at(k); }
};

// Throws std::runtime_error on malformed input.
Json json_parse(const std::string& text);
std::vector<uint8_t> from_hex(const std::string& hex);
