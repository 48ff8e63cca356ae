// Part decompose: who owns each particle and each contact (DESIGN.md sections 3-4); the
// hierarchical ORB of thesis 9.4.2 (Fig. 9.5) with the load balancing of 9.4.3 (Eq.
// 9.5-9.7), and graph partitions of the contacts (not in the thesis).
//
// Pure, serial algorithms (the MPI driver that moves particles comes elsewhere):
//  * OrbTree: the thesis's hierarchical orthogonal recursive bisection for any Np
//    (9.4.2, Fig. 9.5): cuts on the global cell grid of the cell method, cut direction
//    minimising the boundary length, O(log Np) owner search, and the adaptive load
//    balancing of 9.4.3 (sigma_T of Eq. 9.5, capacities nu_j of Eq. 9.6-9.7).
//  * Strips: plain slabs along the longest axis (equal area or equal particle count).
//  * The contact graph (a vertex per contact, an edge between two contacts that share a
//    body: exactly the coupling that becomes a parallel update when it is cut),
//    partitioned by METIS 5.1 k-way or by PETSc's MatPartitioning (ptscotch, hierarch),
//    the particle assignment that follows from it, and the quality report (edge cut,
//    boundary-contact fraction p, imbalance, migrated particles).
//  * A registry of partitioners by name (-cd_partition_type): orb, metis, ptscotch,
//    hierarch, strips.
#pragma once
#include <petscsys.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace nscd {

// ------------------------------------------------------------------------------------
// The global cell grid of the cell method (9.4.2): domain boundaries lie on its lines.

struct CellGrid {
  double x0 = 0, y0 = 0;     // lower-left corner
  double ax = 1, ay = 1;     // cell size
  PetscInt ncx = 1, ncy = 1; // number of cells per direction

  // Cell index of a coordinate, clamped to the grid (points outside belong to the edge cell).
  PetscInt cell_x(double x) const;
  PetscInt cell_y(double y) const;
  double line_x(PetscInt i) const { return x0 + (double)i * ax; }
  double line_y(PetscInt j) const { return y0 + (double)j * ay; }
  PetscInt n_cells() const { return ncx * ncy; }
  double width() const { return (double)ncx * ax; }
  double height() const { return (double)ncy * ay; }
  // The grid of [xlo, xhi] x [ylo, yhi] with the largest cells not smaller than min_cell
  // (at least one cell per direction).
  static CellGrid covering(double xlo, double xhi, double ylo, double yhi, double min_cell);
};

// Cells [i0, i1) x [j0, j1) of a CellGrid.
struct CellRect {
  PetscInt i0 = 0, i1 = 0, j0 = 0, j1 = 0;
  PetscInt nx() const { return i1 - i0; }
  PetscInt ny() const { return j1 - j0; }
  PetscInt n_cells() const { return nx() * ny(); }
  bool empty() const { return nx() <= 0 || ny() <= 0; }
  bool contains(PetscInt i, PetscInt j) const { return i >= i0 && i < i1 && j >= j0 && j < j1; }
  double xlo(const CellGrid &g) const { return g.line_x(i0); }
  double xhi(const CellGrid &g) const { return g.line_x(i1); }
  double ylo(const CellGrid &g) const { return g.line_y(j0); }
  double yhi(const CellGrid &g) const { return g.line_y(j1); }
  double area(const CellGrid &g) const { return (double)n_cells() * g.ax * g.ay; }
  bool operator==(const CellRect &o) const
  {
    return i0 == o.i0 && i1 == o.i1 && j0 == o.j0 && j1 == o.j1;
  }
};

// ------------------------------------------------------------------------------------
// ORB tree (9.4.2-9.4.3).

struct OrbNode {
  int parent = -1, left = -1, right = -1;
  int level = 0;
  int first = 0, count = 1; // the leaves under this node are the ranks [first, first+count)
  // Internal nodes only:
  double share = 0;  // target fraction of the node's area for the left child (Eq. 9.7)
  int axis = -1;     // 0: cut along x = const (a vertical line), 1: cut along y = const
  PetscInt cut = 0;  // global index of the cell line of the cut
  CellRect rect;
  bool leaf() const { return left < 0; }
};

// One internal node's cut, for printing and tests.
struct OrbCut {
  int node = 0, level = 0, axis = 0;
  PetscInt line = 0;   // cell line index (x line when axis = 0, y line when axis = 1)
  double coord = 0;    // its coordinate
  double lo = 0, hi = 0; // extent of the cut along the other axis
  double share = 0;    // target share of the left child
  double realised = 0; // realised share of the left child's cells after rounding
  int n_left = 0, n_right = 0; // leaves (ranks) on either side
};

// Eq. 9.5: sigma_T = sqrt(<T^2> - <T>^2) / <T> (0 for an empty or all-zero T).
double load_imbalance(const std::vector<double> &T);

class OrbTree {
public:
  OrbTree() = default;
  // The tree of Fig. 9.5(a) for np leaves, with the initial shares (leaves left) /
  // (leaves in node), cut on grid. With at least 2 np cells no rank gets an empty
  // rectangle (tested up to 12 x 12 cells); with fewer, some may.
  OrbTree(const CellGrid &grid, int np);

  int np() const { return np_; }
  int depth() const;  // largest leaf level (0 for np = 1)
  const CellGrid &grid() const { return grid_; }
  const std::vector<OrbNode> &nodes() const { return nodes_; } // nodes()[0] is the root
  int leaf_node(int rank) const { return leaf_[rank]; }

  // O(log Np) descent. Points outside the grid belong to the nearest edge cell.
  int owner(double x, double y) const;
  int owner_cell(PetscInt i, PetscInt j) const;
  const CellRect &rect(int rank) const { return nodes_[leaf_[rank]].rect; }
  std::vector<CellRect> rects() const;
  std::vector<double> volumes() const; // area of each rank's rectangle

  // Fractional target shares per node (0 for leaves); set_shares recuts the tree.
  std::vector<double> shares() const;
  void set_shares(const std::vector<double> &share);
  // Same shares on a new grid (e.g. after the box moved).
  void set_grid(const CellGrid &grid);

  // Eq. 9.6-9.7: share_j = nu_j / (nu_j + nu_k), nu_j = sum of V_i / T_i over the leaves
  // of branch j, at every internal node, then a top-down recut. V empty: volumes().
  // relax in (0, 1] (not in the thesis, which is relax = 1) moves each share only part
  // of the way, share <- (1 - relax) share + relax nu_j/(nu_j + nu_k): Eq. 9.6 assumes
  // uniform work density inside a domain and overshoots (and can oscillate) when the
  // density jumps, e.g. at the free surface of a packing.
  void balance(const std::vector<double> &T, const std::vector<double> &V = {}, double relax = 1);
  // The thesis's test: balance only if sigma_T >= threshold. Returns true if it did.
  bool balance_if_needed(const std::vector<double> &T, const std::vector<double> &V,
                         double threshold, double *sigma = nullptr, double relax = 1);

  std::vector<OrbCut> cut_positions() const;
  std::string describe() const;

private:
  void recut();
  CellGrid grid_;
  int np_ = 0;
  std::vector<OrbNode> nodes_;
  std::vector<int> leaf_; // rank -> node
};

// ------------------------------------------------------------------------------------
// Strips: np slabs along the longest axis, bounded by cell lines.

class Strips {
public:
  Strips() = default;
  static Strips equal_area(const CellGrid &grid, int np);
  // Boundaries at the cell lines nearest to equal particle counts (n particle centres).
  static Strips equal_count(const CellGrid &grid, int np, PetscInt n, const double *x,
                            const double *y);
  // The strips of a saved state (lines(), axis(); restart).
  static Strips from_lines(const CellGrid &grid, int axis, const std::vector<PetscInt> &lines);
  int np() const { return (int)lines_.size() - 1; }
  int axis() const { return axis_; } // 0: slabs side by side along x; 1: along y
  const std::vector<PetscInt> &lines() const { return lines_; } // np+1 cell lines
  const CellGrid &grid() const { return grid_; }
  int owner(double x, double y) const;
  int owner_cell(PetscInt i, PetscInt j) const;
  CellRect rect(int rank) const;
  std::vector<CellRect> rects() const;
  std::string describe() const;

private:
  CellGrid grid_;
  int axis_ = 0;
  std::vector<PetscInt> lines_;
};

// ------------------------------------------------------------------------------------
// The contact graph.

struct ContactGraphOptions {
  // A body with more contacts than this links them in a ring instead of a clique
  // (k(k-1)/2 edges). Walls (negative ids) are global and never link their contacts.
  PetscInt max_clique = 16;
};

struct ContactGraph {
  PetscInt n = 0;                         // vertices = contacts
  std::vector<PetscInt> xadj, adjncy;     // symmetric CSR, no self loops, rows sorted
  std::vector<PetscInt> adjwgt;           // bodies two contacts share (1, or 2 for a double contact)
  std::vector<PetscInt> vwgt;             // vertex weights (1 when none were given)
  std::vector<std::int64_t> body;         // distinct bodies (gid >= 0), sorted
  std::vector<PetscInt> bxadj, bcontact;  // body -> its contacts (CSR)
  PetscInt n_capped = 0;                  // bodies linked as a ring (degree > max_clique)
  PetscInt n_edges() const { return (PetscInt)adjncy.size() / 2; }
  PetscInt body_index(std::int64_t gid) const; // -1 when the body has no contact
};

// Contacts c in [0, n) join bodies bi[c] and bj[c] (global ids; negative = wall);
// vwgt may be null. Id = std::int32_t or std::int64_t (PetscInt is one of them).
template <class Id>
PetscErrorCode contact_graph_build(PetscInt n, const Id *bi, const Id *bj, const PetscInt *vwgt,
                                   const ContactGraphOptions &opt, ContactGraph *g);

struct GraphPartitionOptions {
  PetscInt seed = 0;     // METIS_OPTION_SEED
  PetscInt ufactor = 30; // METIS_OPTION_UFACTOR: allowed imbalance 1 + ufactor/1000
  bool contig = false;   // METIS_OPTION_CONTIG
};

// METIS_PartGraphKway (edge weights = adjwgt). nparts = 1 gives all zeros; when there are
// no more contacts than parts, contact c goes to part c.
PetscErrorCode partition_graph_metis(const ContactGraph &g, int nparts,
                                     const GraphPartitionOptions &opt, std::vector<int> *part);

// The same graph as a MATMPIADJ on comm (PETSC_COMM_SELF, or a parallel communicator on
// which every rank passes the same graph: each rank contributes its block of rows and the
// result is gathered), partitioned by MatPartitioning of the given type ("ptscotch",
// "hierarch", "average", ...). hierarch uses ptscotch on both levels, with
// min(size, nparts)-divisor coarse parts (override with -nscd_hierarch_mat_partitioning_*).
// If failure is non-null, an error inside MatPartitioning is not raised but described
// there (part is then empty): this is how to tell that a type is unavailable.
PetscErrorCode partition_graph_petsc(MPI_Comm comm, const ContactGraph &g, int nparts,
                                     const std::string &type, std::vector<int> *part,
                                     std::string *failure = nullptr);

// Each body in ids[0, n) goes to the part holding most of its contacts (ties: smaller part);
// a body without contacts goes to fallback[k] (0 when fallback is null).
template <class Id>
PetscErrorCode assign_particles(const ContactGraph &g, const std::vector<int> &contact_part,
                                PetscInt n, const Id *ids, const int *fallback,
                                std::vector<int> *particle_part);

struct PartitionQuality {
  int nparts = 1;
  PetscInt n_contacts = 0;
  PetscInt edge_cut = 0;           // sum of adjwgt over the cut edges of the graph
  PetscInt n_boundary = 0;         // contacts sharing a body with a contact of another part
  double boundary_fraction = 0;    // p = n_boundary / n_contacts (thesis 9.4.1)
  double imbalance = 1;            // max / mean of the contact weight per part
  double particle_imbalance = 1;   // max / mean of the particles per part
  PetscInt migrated = -1;          // particles whose part changed (-1: unknown)
  PetscInt empty_parts = 0;        // parts without contacts
  std::vector<double> part_weight; // contact weight per part
  std::string str() const;
};

PetscErrorCode partition_quality(const ContactGraph &g, const std::vector<int> &contact_part,
                                 int nparts, PartitionQuality *q);
// Fills particle_imbalance and (when previous is non-null) migrated.
void partition_quality_particles(const std::vector<int> &particle_part, const int *previous,
                                 int nparts, PartitionQuality *q);

// ------------------------------------------------------------------------------------
// Partitioners behind one registry.

struct PartitionProblem {
  int nparts = 1;
  CellGrid grid;                           // geometric partitioners and fallback owners
  PetscInt n_particles = 0;
  const PetscInt *gid = nullptr;           // global ids of the particles to assign
  const double *x = nullptr, *y = nullptr; // their centres
  const int *previous = nullptr;           // their previous parts (migration count, fallback)
  PetscInt n_contacts = 0;
  const PetscInt *ci = nullptr, *cj = nullptr; // contact bodies (gid; negative = wall)
  const double *cx = nullptr, *cy = nullptr;   // contact positions (optional, geometric)
  const PetscInt *cweight = nullptr;           // contact weights (optional)
  // For the MatPartitioning ones. PT-Scotch is not deterministic in this build: on
  // PETSC_COMM_SELF two ranks may get different answers for the same graph, so pass the
  // communicator of the ranks that must agree (every rank then passes the same problem).
  MPI_Comm comm = PETSC_COMM_SELF;
};

struct PartitionResult {
  std::vector<int> particle_part; // per particle of the problem
  std::vector<int> contact_part;  // per contact of the problem
  PartitionQuality quality;
};

// Geometric partitioners own particles by their centre and contacts by their position
// (cx, cy), or, without positions, by the part of their first non-wall body. Graph
// partitioners own contacts by the graph partition and particles by assign_particles,
// with the previous part (or else the equal-area ORB owner) for particles without contacts.
class Partitioner {
public:
  virtual ~Partitioner() = default;
  virtual const char *type() const = 0;
  virtual bool geometric() const { return false; }
  virtual PetscErrorCode partition(const PartitionProblem &pb, PartitionResult *res) = 0;
  // Geometric ones: the owner of a point in the last partition (-1 otherwise).
  virtual int owner(double x, double y) const { return -1; }
  // Adaptive load balancing after a step (orb only; others leave moved = false).
  virtual PetscErrorCode rebalance(const std::vector<double> &T, const std::vector<double> &V,
                                   double threshold, bool *moved)
  {
    *moved = false;
    return 0;
  }
  virtual std::string describe() const { return type(); }

  ContactGraphOptions graph_options;
  GraphPartitionOptions metis_options;
};

using PartitionerCreateFn = PetscErrorCode (*)(std::unique_ptr<Partitioner> *);

PetscErrorCode partitioner_register(const std::string &name, PartitionerCreateFn create,
                                    const std::string &help);
PetscErrorCode partitioner_create(const std::string &name, std::unique_ptr<Partitioner> *p);
std::vector<std::string> partitioner_types(); // registration order: orb metis ptscotch hierarch strips
std::string partitioner_help();               // one line per type, for -help
// A PetscFunctionList of the registered constructors, for PetscOptionsFList (caller destroys).
PetscErrorCode partitioner_function_list(PetscFunctionList *list);

// The built-in constructors.
PetscErrorCode PartitionerCreate_Orb(std::unique_ptr<Partitioner> *p);
PetscErrorCode PartitionerCreate_Strips(std::unique_ptr<Partitioner> *p);
PetscErrorCode PartitionerCreate_Metis(std::unique_ptr<Partitioner> *p);
PetscErrorCode PartitionerCreate_PTScotch(std::unique_ptr<Partitioner> *p);
PetscErrorCode PartitionerCreate_Hierarch(std::unique_ptr<Partitioner> *p);

// Geometric partitioners share this: particle parts from owner(), contact parts from
// positions or first bodies, then the quality (graph built with opt).
PetscErrorCode partition_geometric(const Partitioner &p, const PartitionProblem &pb,
                                   const ContactGraphOptions &opt, PartitionResult *res);

// The ORB partitioner, exposed for the driver's load balancing.
class OrbPartitioner : public Partitioner {
public:
  const char *type() const override { return "orb"; }
  bool geometric() const override { return true; }
  PetscErrorCode partition(const PartitionProblem &pb, PartitionResult *res) override;
  int owner(double x, double y) const override { return tree_.np() ? tree_.owner(x, y) : -1; }
  PetscErrorCode rebalance(const std::vector<double> &T, const std::vector<double> &V,
                           double threshold, bool *moved) override;
  std::string describe() const override { return tree_.describe(); }
  const OrbTree &tree() const { return tree_; }
  // The tree of a saved state: np ranks on grid with the given shares (tree().shares()).
  void restore(const CellGrid &grid, int np, const std::vector<double> &shares)
  {
    tree_ = OrbTree(grid, np);
    tree_.set_shares(shares);
  }
  double last_sigma = 0; // sigma_T of the last rebalance call
  double relax = 1;      // see OrbTree::balance

private:
  OrbTree tree_;
};

class StripsPartitioner : public Partitioner {
public:
  const char *type() const override { return "strips"; }
  bool geometric() const override { return true; }
  PetscErrorCode partition(const PartitionProblem &pb, PartitionResult *res) override;
  int owner(double x, double y) const override { return strips_.np() > 0 ? strips_.owner(x, y) : -1; }
  std::string describe() const override { return strips_.describe(); }
  const Strips &strips() const { return strips_; }
  void restore(const Strips &s) { strips_ = s; }  // a saved state (restart)
  bool by_count = false; // equal particle count instead of equal area

private:
  Strips strips_;
};

} // namespace nscd
