#pragma once
/// The benchmarks' check that two OctoMap trees hold the same leaves
/// (propeml_bench's lazy insert, propeml_bench_integration's lazy path).

#include <octomap/OcTree.h>

#include <cstddef>

namespace propeml::bench {

/// Nodes where the two trees' leaves differ: a leaf of one that the other
/// does not know, or other log-odds. The trees may be pruned differently
/// (the eager update prunes, the lazy one does not), so each tree's leaves
/// are looked up in the other at their own depth.
inline std::size_t leafDifferences(const octomap::OcTree& a, const octomap::OcTree& b) {
  std::size_t differ = 0;
  auto oneWay = [&differ](const octomap::OcTree& x, const octomap::OcTree& y) {
    for (auto it = x.begin_leafs(), end = x.end_leafs(); it != end; ++it) {
      // y's node there: a leaf (at that depth or pruned above), an inner
      // node (y finer: its leaves are checked the other way), or none
      const octomap::OcTreeNode* n = y.search(it.getKey(), it.getDepth());
      if (!n) {
        ++differ;
      } else if (!y.nodeHasChildren(n) && n->getLogOdds() != it->getLogOdds()) {
        ++differ;
      }
    }
  };
  oneWay(a, b);
  oneWay(b, a);
  return differ;
}

}  // namespace propeml::bench
