// Part base: the source revision this build was made from (written into every JSON
// summary and HDF5 snapshot): the short git hash, with "-dirty" when tracked files
// differed from it at build time; "unknown" outside a git checkout. Regenerated at every
// build. Thesis: none (the provenance of every result).
#pragma once

namespace nscd {
const char *git_revision();
} // namespace nscd
