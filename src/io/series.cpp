// CSV time series and JSON run summaries (io.hpp).
#include "nscd/io.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace nscd {

// ---- StepLog ------------------------------------------------------------------------

StepLog::~StepLog()
{
  if (f_) std::fclose(f_);
}

PetscErrorCode StepLog::open(const std::string &path, const std::vector<std::string> &columns, MPI_Comm comm)
{
  PetscFunctionBeginUser;
  PetscCheck(!open_, comm, PETSC_ERR_ORDER, "StepLog is already open");
  PetscCheck(!columns.empty(), comm, PETSC_ERR_ARG_WRONG, "StepLog needs at least one column");
  for (const std::string &c : columns)
    PetscCheck(c.find_first_of(",\n\r\"") == std::string::npos, comm, PETSC_ERR_ARG_WRONG,
               "CSV column name '%s' contains a comma, quote or newline", c.c_str());
  PetscCallMPI(MPI_Comm_rank(comm, &rank_));
  columns_ = columns;
  int ok = 1;
  if (rank_ == 0) {
    f_ = std::fopen(path.c_str(), "w");
    if (f_) {
      for (size_t k = 0; k < columns.size(); ++k) std::fprintf(f_, "%s%s", k ? "," : "", columns[k].c_str());
      std::fputc('\n', f_);
      ok = std::fflush(f_) == 0;
    } else {
      ok = 0;
    }
  }
  PetscCallMPI(MPI_Bcast(&ok, 1, MPI_INT, 0, comm));
  PetscCheck(ok, comm, PETSC_ERR_FILE_OPEN, "cannot write CSV file %s", path.c_str());
  open_ = true;
  PetscFunctionReturn(0);
}

PetscErrorCode StepLog::row(const std::vector<double> &values)
{
  PetscFunctionBeginUser;
  PetscCheck(open_, PETSC_COMM_SELF, PETSC_ERR_ORDER, "StepLog::row before open");
  PetscCheck(values.size() == columns_.size(), PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ,
             "StepLog row has %d values for %d columns", (int)values.size(), (int)columns_.size());
  if (rank_ != 0) PetscFunctionReturn(0);
  for (size_t k = 0; k < values.size(); ++k) std::fprintf(f_, "%s%.17g", k ? "," : "", values[k]);
  std::fputc('\n', f_);
  PetscCheck(std::fflush(f_) == 0, PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "cannot write CSV row");
  PetscFunctionReturn(0);
}

PetscErrorCode StepLog::close()
{
  PetscFunctionBeginUser;
  if (f_) {
    const int e = std::fclose(f_);
    f_ = nullptr;
    PetscCheck(e == 0, PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "cannot close CSV file");
  }
  open_ = false;
  PetscFunctionReturn(0);
}

bool read_csv(const std::string &path, std::vector<std::string> *columns, std::vector<std::vector<double>> *rows)
{
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  if (!std::getline(in, line)) return false;
  std::vector<std::string> cols;
  {
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cols.push_back(c);
  }
  std::vector<std::vector<double>> data;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<double> r;
    const char *s = line.c_str();
    while (true) {
      char *end = nullptr;
      errno = 0;
      const double v = std::strtod(s, &end);
      if (end == s) return false;  // not a number (strtod accepts nan and inf)
      r.push_back(v);
      if (*end == ',') s = end + 1;
      else if (*end == '\0' || *end == '\r') break;
      else return false;
    }
    if (r.size() != cols.size()) return false;
    data.push_back(std::move(r));
  }
  if (columns) *columns = std::move(cols);
  if (rows) *rows = std::move(data);
  return true;
}

// ---- JsonWriter ---------------------------------------------------------------------

std::string JsonWriter::quote(const std::string &s)
{
  std::string o = "\"";
  for (unsigned char ch : s) {
    switch (ch) {
    case '"': o += "\\\""; break;
    case '\\': o += "\\\\"; break;
    case '\b': o += "\\b"; break;
    case '\f': o += "\\f"; break;
    case '\n': o += "\\n"; break;
    case '\r': o += "\\r"; break;
    case '\t': o += "\\t"; break;
    default:
      if (ch < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\u%04x", ch);
        o += buf;
      } else {
        o += (char)ch;
      }
    }
  }
  return o + "\"";
}

std::string JsonWriter::number(double v)
{
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

JsonWriter::Entry &JsonWriter::slot(const std::string &key)
{
  for (Entry &e : entries_)
    if (e.key == key) {
      e.leaf.clear();
      e.object.clear();
      return e;
    }
  entries_.push_back(Entry());
  entries_.back().key = key;
  return entries_.back();
}

JsonWriter &JsonWriter::add(const std::string &key, const std::string &v)
{
  slot(key).leaf = quote(v);
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, const char *v) { return add(key, std::string(v ? v : "")); }
JsonWriter &JsonWriter::add(const std::string &key, bool v)
{
  slot(key).leaf = v ? "true" : "false";
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, double v)
{
  slot(key).leaf = number(v);
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, long long v)
{
  slot(key).leaf = std::to_string(v);
  return *this;
}
JsonWriter &JsonWriter::add_null(const std::string &key)
{
  slot(key).leaf = "null";
  return *this;
}

namespace {
template <class T, class F>
std::string array(const std::vector<T> &v, F item)
{
  std::string o = "[";
  for (size_t k = 0; k < v.size(); ++k) {
    if (k) o += ", ";
    o += item(v[k]);
  }
  return o + "]";
}
} // namespace

JsonWriter &JsonWriter::add(const std::string &key, const std::vector<double> &v)
{
  slot(key).leaf = array(v, number);
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, const std::vector<std::vector<double>> &v)
{
  slot(key).leaf = array(v, [](const std::vector<double> &r) { return array(r, number); });
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, const std::vector<long long> &v)
{
  slot(key).leaf = array(v, [](long long x) { return std::to_string(x); });
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, const std::vector<std::string> &v)
{
  slot(key).leaf = array(v, quote);
  return *this;
}
JsonWriter &JsonWriter::add(const std::string &key, const JsonWriter &object)
{
  JsonWriter copy = object;  // object may be *this or contain the slot
  Entry &e = slot(key);
  e.object.push_back(std::move(copy));
  return *this;
}

void JsonWriter::render(std::string &out, int indent, int level) const
{
  if (entries_.empty()) {
    out += "{}";
    return;
  }
  const std::string nl = indent > 0 ? "\n" : "", pad((size_t)(indent * (level + 1)), ' '),
                    pad0((size_t)(indent * level), ' ');
  out += "{" + nl;
  for (size_t k = 0; k < entries_.size(); ++k) {
    const Entry &e = entries_[k];
    out += pad + quote(e.key) + (indent > 0 ? ": " : ":");
    if (!e.object.empty()) e.object[0].render(out, indent, level + 1);
    else out += e.leaf;
    if (k + 1 < entries_.size()) out += ",";
    out += nl;
  }
  out += pad0 + "}";
}

std::string JsonWriter::str(int indent) const
{
  std::string out;
  render(out, indent, 0);
  if (indent > 0) out += "\n";
  return out;
}

PetscErrorCode JsonWriter::write(const std::string &path, MPI_Comm comm, int indent) const
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  int ok = 1;
  if (rank == 0) {
    const std::string tmp = path + ".tmp", text = str(indent);
    std::FILE *f = std::fopen(tmp.c_str(), "w");
    ok = f != nullptr;
    if (f) {
      ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
      ok = (std::fclose(f) == 0) && ok;
      ok = ok && std::rename(tmp.c_str(), path.c_str()) == 0;
    }
  }
  PetscCallMPI(MPI_Bcast(&ok, 1, MPI_INT, 0, comm));
  PetscCheck(ok, comm, PETSC_ERR_FILE_WRITE, "cannot write JSON file %s", path.c_str());
  PetscFunctionReturn(0);
}

} // namespace nscd
