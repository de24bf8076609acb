//! The crate graph's rules as data and the checker that applies them: `check(&Graph, &Rules) -> Vec<Violation>`.
//!
//! A [`Graph`] holds every package of a build (project and third-party) with its normal dependencies
//! (`kind = null` and build-dependencies; dev-dependencies are exempt). [`Graph::from_metadata`] reads it from
//! `cargo metadata --format-version 1` (the full resolve, so features decide which optional dependencies count).
//! The workspace's own table is in `tests/tests/layering.rs` and `docs/ARCHITECTURE.md` (Layers).
//!
//! Not here: running cargo (the integration test does), rules about dev-dependencies, versions or features.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt;

/// One package of the graph.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Package {
    /// A workspace member (the rules apply to these; third-party packages only carry paths).
    pub project: bool,
    /// Has a `bin` target.
    pub binary: bool,
    /// Names of its normal and build dependencies.
    pub deps: BTreeSet<String>,
}

/// Packages by name, with their normal dependencies.
///
/// Two versions of one third-party crate are one node (the rules are about names).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Graph {
    /// Every package, by name.
    pub packages: BTreeMap<String, Package>,
}

impl Graph {
    /// Adds (or extends) a workspace member.
    pub fn project(&mut self, name: &str, binary: bool, deps: &[&str]) -> &mut Self {
        self.add(name, true, binary, deps)
    }

    /// Adds (or extends) a third-party package.
    pub fn external(&mut self, name: &str, deps: &[&str]) -> &mut Self {
        self.add(name, false, false, deps)
    }

    fn add(&mut self, name: &str, project: bool, binary: bool, deps: &[&str]) -> &mut Self {
        let p = self.packages.entry(name.to_string()).or_default();
        p.project |= project;
        p.binary |= binary;
        p.deps.extend(deps.iter().map(|d| d.to_string()));
        for d in deps {
            self.packages.entry(d.to_string()).or_default();
        }
        self
    }

    /// The graph of `cargo metadata --format-version 1` output (without `--no-deps`: the resolve is needed).
    pub fn from_metadata(metadata: &serde_json::Value) -> Result<Graph, String> {
        let str_of = |v: &serde_json::Value, key: &str| -> Result<String, String> {
            v[key].as_str().map(str::to_string).ok_or_else(|| format!("metadata: `{key}` missing in {v}"))
        };
        let array = |v: &serde_json::Value, key: &str| -> Result<Vec<serde_json::Value>, String> {
            v[key].as_array().cloned().ok_or_else(|| format!("metadata: `{key}` is not an array"))
        };
        let members: BTreeSet<String> =
            array(metadata, "workspace_members")?.iter().filter_map(|m| m.as_str().map(str::to_string)).collect();
        let mut name_of = BTreeMap::new();
        let mut graph = Graph::default();
        for p in array(metadata, "packages")? {
            let id = str_of(&p, "id")?;
            let name = str_of(&p, "name")?;
            let binary = array(&p, "targets")?
                .iter()
                .any(|t| t["kind"].as_array().is_some_and(|k| k.iter().any(|k| k == "bin")));
            graph.add(&name, members.contains(&id), binary, &[]);
            name_of.insert(id, name);
        }
        let resolve = &metadata["resolve"];
        if resolve.is_null() {
            return Err("metadata has no `resolve` (run without --no-deps)".into());
        }
        for node in array(resolve, "nodes")? {
            let from = name_of.get(&str_of(&node, "id")?).ok_or("metadata: a resolve node is not a package")?;
            for dep in array(&node, "deps")? {
                let normal = array(&dep, "dep_kinds")?.iter().any(|k| k["kind"].is_null() || k["kind"] == "build");
                if normal {
                    let to = name_of.get(&str_of(&dep, "pkg")?).ok_or("metadata: resolve names an unknown package")?;
                    graph.packages.get_mut(from).expect("every node is a package").deps.insert(to.clone());
                }
            }
        }
        Ok(graph)
    }

    /// The shortest dependency path from `from` to `to` (both ends included), if `to` is reachable.
    pub fn path(&self, from: &str, to: &str) -> Option<Vec<String>> {
        let mut came_from: BTreeMap<&str, &str> = BTreeMap::new();
        let mut queue = VecDeque::from([from]);
        while let Some(at) = queue.pop_front() {
            for next in self.packages.get(at).into_iter().flat_map(|p| &p.deps) {
                if next == from || came_from.contains_key(next.as_str()) {
                    continue;
                }
                came_from.insert(next, at);
                if next == to {
                    let mut path = vec![to.to_string()];
                    let mut back = to;
                    while back != from {
                        back = came_from[back];
                        path.push(back.to_string());
                    }
                    path.reverse();
                    return Some(path);
                }
                queue.push_back(next);
            }
        }
        None
    }

    fn projects(&self) -> impl Iterator<Item = (&String, &Package)> {
        self.packages.iter().filter(|(_, p)| p.project)
    }

    fn is_project(&self, name: &str) -> bool {
        self.packages.get(name).is_some_and(|p| p.project)
    }
}

/// Only `allowed` may depend directly on `dependency`.
#[derive(Debug, Clone, Copy)]
pub struct DirectOnly {
    /// The guarded dependency (usually a third-party crate).
    pub dependency: &'static str,
    /// The project crates that may name it in their `[dependencies]`.
    pub allowed: &'static [&'static str],
    /// What the rule is for.
    pub why: &'static str,
}

/// `package` has no project dependency outside `allowed`.
#[derive(Debug, Clone, Copy)]
pub struct ProjectDepsOnly {
    /// The constrained crate.
    pub package: &'static str,
    /// Its permitted project dependencies.
    pub allowed: &'static [&'static str],
    /// What the rule is for.
    pub why: &'static str,
}

/// `from` reaches none of `to`, through any chain of normal dependencies (third-party crates included).
#[derive(Debug, Clone, Copy)]
pub struct Unreachable {
    /// The crate whose dependency tree is constrained.
    pub from: &'static str,
    /// Packages that must not be in that tree.
    pub to: &'static [&'static str],
    /// What the rule is for.
    pub why: &'static str,
}

/// The rules, as data.
#[derive(Debug, Clone, Copy)]
pub struct Rules {
    /// `layers[n]` are the project crates of layer `n`; a crate depends only on project crates of strictly lower
    /// layers, and every project crate is in the table.
    pub layers: &'static [&'static [&'static str]],
    /// No project crate with a `bin` target depends on another one.
    pub binaries_independent: bool,
    /// Guarded direct dependencies.
    pub direct_only: &'static [DirectOnly],
    /// Crates with a closed list of project dependencies.
    pub project_deps_only: &'static [ProjectDepsOnly],
    /// Transitive exclusions.
    pub unreachable: &'static [Unreachable],
}

impl Rules {
    /// The layer of a crate in the table.
    pub fn layer_of(&self, name: &str) -> Option<usize> {
        self.layers.iter().position(|layer| layer.contains(&name))
    }
}

/// One broken rule, with the edge (or path) that breaks it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Violation {
    /// A project crate that the layer table does not list.
    Unlisted {
        /// The crate.
        package: String,
    },
    /// A dependency on a project crate of the same or a higher layer.
    Layer {
        /// The depending crate.
        from: String,
        /// Its layer.
        from_layer: usize,
        /// The dependency.
        to: String,
        /// Its layer.
        to_layer: usize,
    },
    /// A binary crate depending on a binary crate.
    BinaryOnBinary {
        /// The depending binary crate.
        from: String,
        /// The binary crate it depends on.
        to: String,
    },
    /// A direct dependency that only other crates may have.
    DirectOnly {
        /// The depending crate.
        from: String,
        /// The guarded dependency.
        to: String,
        /// Who may depend on it.
        allowed: &'static [&'static str],
        /// What the rule is for.
        why: &'static str,
    },
    /// A project dependency outside a crate's closed list.
    ProjectDepsOnly {
        /// The constrained crate.
        from: String,
        /// The dependency outside its list.
        to: String,
        /// The list.
        allowed: &'static [&'static str],
        /// What the rule is for.
        why: &'static str,
    },
    /// A crate reaching an excluded package.
    Reaches {
        /// The shortest path, from the constrained crate to the excluded package.
        path: Vec<String>,
        /// What the rule is for.
        why: &'static str,
    },
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Violation::Unlisted { package } => write!(
                f,
                "layers: project crate `{package}` has no layer; add it to the layer table in docs/ARCHITECTURE.md \
                 and the test (tests/tests/layering.rs)"
            ),
            Violation::Layer { from, from_layer, to, to_layer } => write!(
                f,
                "layers: `{from}` (layer {from_layer}) depends on `{to}` (layer {to_layer}); a crate may depend only \
                 on project crates of strictly lower layers, so that the graph stays one-way (math at the bottom, \
                 I/O at the edges, binaries on top)"
            ),
            Violation::BinaryOnBinary { from, to } => write!(
                f,
                "binaries: binary crate `{from}` depends on binary crate `{to}`; a binary links only libraries, code \
                 two binaries share belongs in a library crate (else one binary drags in the other's whole tree)"
            ),
            Violation::DirectOnly { from, to, allowed, why } => write!(
                f,
                "direct: `{from}` depends on `{to}`, which only {} may depend on directly: {why}",
                list(allowed)
            ),
            Violation::ProjectDepsOnly { from, to, allowed, why } => write!(
                f,
                "closed list: `{from}` depends on project crate `{to}`; its only project dependencies may be {}: \
                 {why}",
                list(allowed)
            ),
            Violation::Reaches { path, why } => write!(
                f,
                "exclusion: `{}` must not reach `{}`, but does: {}; {why}",
                path[0],
                path[path.len() - 1],
                path.join(" → ")
            ),
        }
    }
}

fn list(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
    quoted.join(", ")
}

/// Every violation of `rules` in `graph`, in a stable order (by rule kind, then by crate).
pub fn check(graph: &Graph, rules: &Rules) -> Vec<Violation> {
    let mut out = Vec::new();
    for (name, _) in graph.projects() {
        if rules.layer_of(name).is_none() {
            out.push(Violation::Unlisted { package: name.clone() });
        }
    }
    for (from, p) in graph.projects() {
        let Some(from_layer) = rules.layer_of(from) else { continue };
        for to in p.deps.iter().filter(|d| graph.is_project(d)) {
            // An unlisted dependency is reported once, as unlisted.
            let Some(to_layer) = rules.layer_of(to) else { continue };
            if to_layer >= from_layer {
                out.push(Violation::Layer { from: from.clone(), from_layer, to: to.clone(), to_layer });
            }
        }
    }
    if rules.binaries_independent {
        for (from, p) in graph.projects().filter(|(_, p)| p.binary) {
            for to in &p.deps {
                if graph.packages.get(to).is_some_and(|d| d.project && d.binary) {
                    out.push(Violation::BinaryOnBinary { from: from.clone(), to: to.clone() });
                }
            }
        }
    }
    for rule in rules.direct_only {
        for (from, p) in graph.projects() {
            if p.deps.contains(rule.dependency) && !rule.allowed.contains(&from.as_str()) {
                out.push(Violation::DirectOnly {
                    from: from.clone(),
                    to: rule.dependency.to_string(),
                    allowed: rule.allowed,
                    why: rule.why,
                });
            }
        }
    }
    for rule in rules.project_deps_only {
        let Some(p) = graph.packages.get(rule.package) else { continue };
        for to in p.deps.iter().filter(|d| graph.is_project(d) && !rule.allowed.contains(&d.as_str())) {
            out.push(Violation::ProjectDepsOnly {
                from: rule.package.to_string(),
                to: to.clone(),
                allowed: rule.allowed,
                why: rule.why,
            });
        }
    }
    for rule in rules.unreachable {
        for to in rule.to {
            if let Some(path) = graph.path(rule.from, to) {
                out.push(Violation::Reaches { path, why: rule.why });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Layers only; every other rule kind's tests add that rule to these (every synthetic crate is listed).
    const LAYERS: Rules = Rules {
        layers: &[&["math", "io"], &["model"], &["app"], &["tool"]],
        binaries_independent: false,
        direct_only: &[],
        project_deps_only: &[],
        unreachable: &[],
    };

    fn layered() -> Graph {
        let mut g = Graph::default();
        g.project("math", false, &["nalgebra"])
            .project("io", false, &[])
            .project("model", false, &["math"])
            .project("app", true, &["model", "io", "math", "clap"])
            .external("nalgebra", &[])
            .external("clap", &[]);
        g
    }

    fn names(path: &[&str]) -> Vec<String> {
        path.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn layers_hold_on_a_layered_graph() {
        assert_eq!(check(&layered(), &LAYERS), vec![]);
    }

    #[test]
    fn an_upward_edge_is_reported() {
        let mut g = layered();
        g.project("math", false, &["model"]);
        let v = check(&g, &LAYERS);
        assert_eq!(v, vec![Violation::Layer { from: "math".into(), from_layer: 0, to: "model".into(), to_layer: 1 }]);
        assert!(v[0].to_string().contains("`math` (layer 0) depends on `model` (layer 1)"), "{}", v[0]);
    }

    #[test]
    fn an_edge_within_a_layer_is_reported() {
        let mut g = layered();
        g.project("io", false, &["math"]);
        assert_eq!(
            check(&g, &LAYERS),
            vec![Violation::Layer { from: "io".into(), from_layer: 0, to: "math".into(), to_layer: 0 }]
        );
    }

    #[test]
    fn a_crate_missing_from_the_table_is_reported_once() {
        let mut g = layered();
        g.project("newcomer", false, &["math"]).project("app", true, &["newcomer"]);
        let v = check(&g, &LAYERS);
        assert_eq!(v, vec![Violation::Unlisted { package: "newcomer".into() }]);
        assert!(v[0].to_string().contains("add it to the layer table in docs/ARCHITECTURE.md"), "{}", v[0]);
    }

    #[test]
    fn third_party_crates_need_no_layer() {
        let mut g = layered();
        g.external("serde", &["serde_derive"]).project("math", false, &["serde"]);
        assert_eq!(check(&g, &LAYERS), vec![]);
    }

    const BINARIES: Rules = Rules { binaries_independent: true, ..LAYERS };

    #[test]
    fn binaries_on_libraries_hold() {
        let mut g = layered();
        g.project("tool", true, &["model"]);
        assert_eq!(check(&g, &BINARIES), vec![]);
    }

    #[test]
    fn a_binary_on_a_binary_is_reported() {
        let mut g = layered();
        g.project("tool", true, &["model", "app"]);
        let v = check(&g, &BINARIES);
        assert_eq!(v, vec![Violation::BinaryOnBinary { from: "tool".into(), to: "app".into() }]);
        assert!(v[0].to_string().contains("binary crate `tool` depends on binary crate `app`"), "{}", v[0]);
    }

    const DIRECT: Rules = Rules {
        direct_only: &[DirectOnly { dependency: "nalgebra", allowed: &["math"], why: "one crate owns the matrices" }],
        ..LAYERS
    };

    #[test]
    fn a_guarded_dependency_of_its_owner_holds() {
        // `model` reaches nalgebra through `math`: only direct dependencies count.
        assert_eq!(check(&layered(), &DIRECT), vec![]);
    }

    #[test]
    fn a_guarded_dependency_elsewhere_is_reported() {
        let mut g = layered();
        g.project("model", false, &["nalgebra"]);
        let v = check(&g, &DIRECT);
        assert_eq!(
            v,
            vec![Violation::DirectOnly {
                from: "model".into(),
                to: "nalgebra".into(),
                allowed: &["math"],
                why: "one crate owns the matrices"
            }]
        );
        assert!(v[0].to_string().contains("which only `math` may depend on directly: one crate owns"), "{}", v[0]);
    }

    const CLOSED: Rules = Rules {
        project_deps_only: &[ProjectDepsOnly { package: "model", allowed: &["math"], why: "the model is math only" }],
        ..LAYERS
    };

    #[test]
    fn a_closed_list_holds_and_ignores_third_party() {
        let mut g = layered();
        g.project("model", false, &["nalgebra"]);
        assert_eq!(check(&g, &CLOSED), vec![]);
    }

    #[test]
    fn a_project_dependency_outside_a_closed_list_is_reported() {
        let mut g = layered();
        g.project("model", false, &["io"]);
        assert_eq!(
            check(&g, &CLOSED),
            vec![Violation::ProjectDepsOnly {
                from: "model".into(),
                to: "io".into(),
                allowed: &["math"],
                why: "the model is math only"
            }]
        );
    }

    const EXCLUDED: Rules = Rules {
        unreachable: &[Unreachable { from: "model", to: &["io", "clap"], why: "the model has no I/O" }],
        ..LAYERS
    };

    #[test]
    fn an_exclusion_holds() {
        assert_eq!(check(&layered(), &EXCLUDED), vec![]);
    }

    #[test]
    fn a_transitive_path_to_an_excluded_crate_is_reported_with_its_path() {
        let mut g = layered();
        // The added edge: nalgebra → clap; the model reaches clap through math and nalgebra.
        g.external("nalgebra", &["clap"]);
        let v = check(&g, &EXCLUDED);
        assert_eq!(
            v,
            vec![Violation::Reaches {
                path: names(&["model", "math", "nalgebra", "clap"]),
                why: "the model has no I/O"
            }]
        );
        assert!(v[0].to_string().contains("model → math → nalgebra → clap"), "{}", v[0]);
    }

    #[test]
    fn paths_are_shortest_and_cycles_end() {
        let mut g = Graph::default();
        g.project("a", false, &["b", "c"]).project("b", false, &["a", "c"]).project("c", false, &["d"]);
        g.project("d", false, &["c"]);
        assert_eq!(g.path("a", "d"), Some(names(&["a", "c", "d"])));
        assert_eq!(g.path("d", "a"), None);
    }

    #[test]
    fn metadata_keeps_normal_and_build_edges_and_drops_dev_edges() {
        let metadata = serde_json::json!({
            "workspace_members": ["path+file:///w/app#0.1.0", "path+file:///w/lib#0.1.0"],
            "packages": [
                { "id": "path+file:///w/app#0.1.0", "name": "app",
                  "targets": [{ "kind": ["bin"] }, { "kind": ["test"] }] },
                { "id": "path+file:///w/lib#0.1.0", "name": "lib", "targets": [{ "kind": ["lib"] }] },
                { "id": "registry+x#cc@1.0.0", "name": "cc", "targets": [{ "kind": ["lib"] }] },
                { "id": "registry+x#proptest@1.0.0", "name": "proptest", "targets": [{ "kind": ["lib"] }] },
            ],
            "resolve": { "nodes": [
                { "id": "path+file:///w/app#0.1.0", "deps": [
                    { "pkg": "path+file:///w/lib#0.1.0", "dep_kinds": [{ "kind": null, "target": null }] },
                    { "pkg": "registry+x#cc@1.0.0", "dep_kinds": [{ "kind": "build", "target": null }] },
                    { "pkg": "registry+x#proptest@1.0.0", "dep_kinds": [{ "kind": "dev", "target": null }] },
                ]},
                { "id": "path+file:///w/lib#0.1.0", "deps": [
                    { "pkg": "registry+x#proptest@1.0.0",
                      "dep_kinds": [{ "kind": "dev", "target": null }, { "kind": null, "target": "cfg(unix)" }] },
                ]},
                { "id": "registry+x#cc@1.0.0", "deps": [] },
                { "id": "registry+x#proptest@1.0.0", "deps": [] },
            ]},
        });
        let mut want = Graph::default();
        want.project("app", true, &["lib", "cc"]).project("lib", false, &["proptest"]);
        want.external("cc", &[]).external("proptest", &[]);
        assert_eq!(Graph::from_metadata(&metadata), Ok(want));
        let no_resolve = serde_json::json!({ "workspace_members": [], "packages": [], "resolve": null });
        assert!(Graph::from_metadata(&no_resolve).unwrap_err().contains("--no-deps"));
    }
}
