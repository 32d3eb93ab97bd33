//! Procedural ShapeNet-like objects, the embedded default training set (LatentFusion trains on
//! ShapeNet): category templates (chair, table, mug, bottle, lamp, tool) and random assemblies built
//! from parametric parts, each part its own material slot. Output is +y up, roughly unit size and not
//! normalised (the caller normalises to a random diameter).

pub mod components;
pub mod profile;

mod assembly;
mod compose;
mod grid;
mod primitives;
#[cfg(test)]
mod tests;

use rand::Rng;

use crate::mesh::TriMesh;

/// Object category of a procedural object (`[generate] categories`, `--categories`: [`Category::name`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum Category {
    /// Seat, back, four legs, optional arms.
    Chair,
    /// Top on legs or a pedestal.
    Table,
    /// Hollow lathed body with a handle.
    Mug,
    /// Lathed body, neck and cap.
    Bottle,
    /// Base, pole and shade.
    Lamp,
    /// Handle and head: hammer, screwdriver or spatula.
    Tool,
    /// 3 to 8 random parts glued together, often mirror-symmetric.
    Assembly,
    /// 1 to 3 ellipsoids, boxes and elliptic cylinders glued together (the CPU feasibility
    /// prototype's objects); not in the default draw.
    Primitives,
}

impl Category {
    /// The ShapeNet-like categories drawn by default, in declaration order.
    pub const DEFAULT: [Category; 7] = [
        Category::Chair,
        Category::Table,
        Category::Mug,
        Category::Bottle,
        Category::Lamp,
        Category::Tool,
        Category::Assembly,
    ];

    /// Every category, in declaration order: the default ones, then primitives.
    pub const ALL: [Category; 8] = {
        let mut all = [Category::Primitives; 8];
        let mut i = 0;
        while i < Self::DEFAULT.len() {
            all[i] = Self::DEFAULT[i];
            i += 1;
        }
        all
    };

    /// Lower-case name, e.g. for object ids.
    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Table => "table",
            Category::Mug => "mug",
            Category::Bottle => "bottle",
            Category::Lamp => "lamp",
            Category::Tool => "tool",
            Category::Assembly => "assembly",
            Category::Primitives => "primitives",
        }
    }
}

impl std::str::FromStr for Category {
    type Err = String;

    /// The category called `name` (as [`Category::name`] gives it); the error lists every name.
    fn from_str(name: &str) -> Result<Category, String> {
        Category::ALL.into_iter().find(|c| c.name() == name).ok_or_else(|| {
            let names: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
            format!("unknown category {name:?}; expected one of {}", names.join(", "))
        })
    }
}

impl TryFrom<String> for Category {
    type Error = String;

    fn try_from(name: String) -> Result<Category, String> {
        name.parse()
    }
}

impl From<Category> for &'static str {
    fn from(category: Category) -> &'static str {
        category.name()
    }
}

/// A random object of `category` (about 2k to 20k triangles, under 1k for a single box; one connected
/// shape).
pub fn object(category: Category, rng: &mut impl Rng) -> TriMesh {
    match category {
        Category::Chair => compose::chair(rng),
        Category::Table => compose::table(rng),
        Category::Mug => compose::mug(rng),
        Category::Bottle => compose::bottle(rng),
        Category::Lamp => compose::lamp(rng),
        Category::Tool => compose::tool(rng),
        Category::Assembly => assembly::assembly(rng),
        Category::Primitives => primitives::primitives(rng),
    }
}

/// A random object of a category drawn uniformly from `categories` (not empty; repeat one to weight it).
pub fn random_object(categories: &[Category], rng: &mut impl Rng) -> (Category, TriMesh) {
    let category = categories[rng.random_range(0..categories.len())];
    (category, object(category, rng))
}
