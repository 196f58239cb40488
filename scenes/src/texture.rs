//! Procedural textures, by name and seed, generated deterministically; and image files.
//!
//! A world must look like its place at 320×240 with as much texture as the place has
//! (paper §V: the tracker lives on real texture; bare walls starve it).

use serde::Deserialize;

/// The procedural textures a material may name (`texture = "bricks"`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum TextureName {
    /// Uniform white (the tint gives the colour): bare walls, test targets.
    Plain,
    /// Value noise at several scales (fractal), gray around mid level.
    Noise,
    /// Brick courses with mortar joints.
    Bricks,
    /// Wooden planks with grain.
    Planks,
    /// Painted wall, faint roller texture, with posters/notices.
    PaintedWall,
    /// Asphalt aggregate with painted parking-bay markings.
    Asphalt,
    /// Grass blades at several scales.
    Grass,
    /// Gravel stones.
    Gravel,
    /// Leaves and gaps (tree crowns, hedges).
    Foliage,
    /// Glossy-looking car paint with a window band and panel lines.
    CarPaint,
    /// Concrete with stains and form lines.
    Concrete,
    /// Black left half, white right half (a geometric target for tests and calibration).
    Edge,
    /// Checkerboard 8×8 (calibration-style target).
    Checker,
}

impl TextureName {
    /// Every texture name, for listings.
    pub const ALL: [TextureName; 13] = [
        TextureName::Plain,
        TextureName::Noise,
        TextureName::Bricks,
        TextureName::Planks,
        TextureName::PaintedWall,
        TextureName::Asphalt,
        TextureName::Grass,
        TextureName::Gravel,
        TextureName::Foliage,
        TextureName::CarPaint,
        TextureName::Concrete,
        TextureName::Edge,
        TextureName::Checker,
    ];
}
