// Checked option readers and the unused-option report (options.hpp).
#include "nscd/base/options.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <set>
#include <string>

namespace nscd {

namespace {

// "-cd_tol" for opt "-tol" read under the prefix "cd_".
std::string full_name(const PetscOptionItems *items, const char opt[])
{
  if (!items->prefix || !items->prefix[0]) return opt;
  return std::string("-") + items->prefix + (opt + 1);
}

// Parses every comma-separated entry of text as a decimal integer and checks that it fits
// PetscInt. Text that is not an integer at all is left to PETSc's own parser.
PetscErrorCode check_int_text(MPI_Comm comm, const char opt[], const char *text)
{
  PetscFunctionBeginUser;
  std::string s(text ? text : "");
  size_t a = 0;
  while (a <= s.size()) {
    size_t b = s.find(',', a);
    if (b == std::string::npos) b = s.size();
    const std::string tok = s.substr(a, b - a);
    if (!tok.empty()) {
      errno = 0;
      char *end = nullptr;
      const long long v = std::strtoll(tok.c_str(), &end, 10);
      const bool numeric = end != tok.c_str() && *end == '\0';
      PetscCheck(!numeric || (errno != ERANGE && v >= PETSC_MIN_INT && v <= PETSC_MAX_INT), comm, PETSC_ERR_ARG_OUTOFRANGE,
                 "%s %s is out of range: integers lie in [%" PetscInt_FMT ", %" PetscInt_FMT "] in this build", opt, tok.c_str(),
                 (PetscInt)PETSC_MIN_INT, (PetscInt)PETSC_MAX_INT);
    }
    a = b + 1;
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode OptionsIntChecked(PetscOptionItems *items, const char opt[], const char text[], const char man[],
                                 PetscInt current, PetscInt *value, PetscBool *set)
{
  PetscBool flg = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsInt_Private(items, opt, text, man, current, value, &flg, PETSC_MIN_INT, PETSC_MAX_INT));
  if (set) *set = flg;
  if (flg) {
    char buf[256];
    PetscBool has = PETSC_FALSE;
    PetscCall(PetscOptionsGetString(items->options, items->prefix, opt, buf, sizeof(buf), &has));
    if (has) PetscCall(check_int_text(items->comm, full_name(items, opt).c_str(), buf));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode OptionsRealChecked(PetscOptionItems *items, const char opt[], const char text[], const char man[],
                                  PetscReal current, PetscReal *value, PetscBool *set)
{
  PetscBool flg = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsReal_Private(items, opt, text, man, current, value, &flg));
  if (set) *set = flg;
  if (flg && !std::isfinite((double)*value)) {
    char buf[256] = "";
    PetscCall(PetscOptionsGetString(items->options, items->prefix, opt, buf, sizeof(buf), nullptr));
    SETERRQ(items->comm, PETSC_ERR_ARG_OUTOFRANGE, "%s %s is not a finite number", full_name(items, opt).c_str(), buf);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode OptionsCheckIntText(MPI_Comm comm, const char opt[])
{
  char buf[4096];
  PetscBool has = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetString(nullptr, nullptr, opt, buf, sizeof(buf), &has));
  if (has) PetscCall(check_int_text(comm, opt, buf));
  PetscFunctionReturn(0);
}

PetscErrorCode OptionsReportUnused(MPI_Comm comm, const char app[], PetscInt *n_unused)
{
  static std::set<std::string> reported;  // each option once per process (the apps report twice)
  PetscInt n = 0, bad = 0;
  char **names = nullptr, **values = nullptr;
  PetscBool strict = PETSC_FALSE, help = PETSC_FALSE;
  std::string list;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsHasHelp(nullptr, &help));
  PetscCall(PetscOptionsGetBool(nullptr, nullptr, "-cd_options_strict", &strict, nullptr));
  if (n_unused) *n_unused = 0;
  if (help) PetscFunctionReturn(0);
  PetscCall(PetscOptionsLeftGet(nullptr, &n, &names, &values));
  for (PetscInt i = 0; i < n; ++i) {
    if (std::strncmp(names[i], "cd_", 3) != 0) continue;
    ++bad;
    list += std::string(" -") + names[i];
    if (!strict && reported.insert(names[i]).second)
      PetscCall(PetscPrintf(comm, "%s: WARNING: option -%s%s%s was given but never used (misspelled, or not an option of this scene, solver or app; see -help)\n",
                            app, names[i], values[i] ? " " : "", values[i] ? values[i] : ""));
  }
  PetscCall(PetscOptionsLeftRestore(nullptr, &n, &names, &values));
  if (n_unused) *n_unused = bad;
  PetscCheck(!strict || bad == 0, comm, PETSC_ERR_ARG_WRONG,
             "unused option(s)%s: misspelled, or not an option of this scene, solver or app (see -help; without -cd_options_strict this is a warning)",
             list.c_str());
  PetscFunctionReturn(0);
}

} // namespace nscd
