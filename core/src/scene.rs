//! The project's scene generator: a lit height field whose ground truth is exact.
//!
//! A textured, bumpy ground with a block on it is seen from straight above (orthographic) and lit
//! by point fixtures with inverse-square fall-off and ray-marched cast shadows, optionally with a
//! white specular lobe (which the one-β-per-pixel model cannot represent) and a sky ambient.
//! [`render`] returns each fixture's image alone under unit white light; since light transport
//! is linear, any capture or relit look is exactly [`compose`] of those images, which is what
//! tests compare the solver's output with.

pub use crate::rng::Rng;
use crate::Image;

/// A point fixture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLight {
    /// World position (x right, y down the image, z up); the ground spans `[0, aspect] × [0, 1]`.
    pub position: [f32; 3],
    /// Radiant intensity under unit white (irradiance = intensity · cos θ / d²).
    pub intensity: f32,
}

/// What to render.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// The fixtures.
    pub lights: Vec<PointLight>,
    /// Strength of a white Blinn-Phong highlight (0 = purely diffuse, the paper's model exactly).
    pub specular: f32,
    /// Strength of a sky ambient (0 = none).
    pub ambient: f32,
    /// Seed of the terrain and texture.
    pub seed: u64,
}

impl SceneSpec {
    /// Two fixtures (key upper left, fill lower right) over a diffuse set, no ambient.
    pub fn two_fixtures(width: usize, height: usize, seed: u64) -> Self {
        let aspect = width as f32 / height as f32;
        SceneSpec {
            width,
            height,
            lights: vec![
                PointLight { position: [0.22 * aspect, 0.25, 0.55], intensity: 0.45 },
                PointLight { position: [0.8 * aspect, 0.72, 0.42], intensity: 0.3 },
            ],
            specular: 0.0,
            ambient: 0.0,
            seed,
        }
    }
}

/// A rendered scene: what each fixture alone gives, and the ambient alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Per fixture, the RGB image under unit white light.
    pub fixtures: Vec<Image>,
    /// The ambient image (every fixture off), if the spec has ambient.
    pub ambient: Option<Image>,
}

/// Compose a frame by linearity: `exposure · (Σ_i colour_i ⊙ fixture_i + ambient)`.
pub fn compose(scene: &Scene, colours: &[[f32; 3]], include_ambient: bool, exposure: f32) -> Image {
    let first = &scene.fixtures[0];
    let mut out = Image::zeros(first.width, first.height, 3);
    for (fixture, colour) in scene.fixtures.iter().zip(colours) {
        out.add_scaled(fixture, colour);
    }
    if let (true, Some(ambient)) = (include_ambient, &scene.ambient) {
        out.add_scaled(ambient, &[1.0; 3]);
    }
    out.scaled(exposure)
}

/// Add zero-mean Gaussian noise of standard deviation `sigma` (deterministic for a seed).
pub fn add_noise(image: &mut Image, sigma: f32, seed: u64) {
    let mut rng = Rng(seed ^ 0x5eed_5e75);
    for plane in &mut image.channels {
        for v in plane.iter_mut() {
            *v += sigma * rng.gaussian();
        }
    }
}

/// Add a sensor's noise to an image: Gaussian with variance `read² + shot · max(I, 0)` per sample
/// (read noise plus the Gaussian limit of photon shot noise).
pub fn add_sensor_noise(image: &mut Image, read: f32, shot: f32, seed: u64) {
    let mut rng = Rng(seed ^ 0x5eed_5407);
    for plane in &mut image.channels {
        for v in plane.iter_mut() {
            *v += (read * read + shot * v.max(0.0)).sqrt() * rng.gaussian();
        }
    }
}

/// Render every fixture alone (and the ambient) for a spec.
pub fn render(spec: &SceneSpec) -> Scene {
    let terrain = Terrain::new(spec);
    let (w, h) = (spec.width, spec.height);
    let mut fixtures = vec![Image::zeros(w, h, 3); spec.lights.len()];
    let mut ambient = (spec.ambient > 0.0).then(|| Image::zeros(w, h, 3));
    const SKY: [f32; 3] = [0.8, 0.9, 1.0];
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let albedo = terrain.albedo(x, y);
            let point = terrain.point(x, y);
            let normal = terrain.normal(x, y);
            for (image, light) in fixtures.iter_mut().zip(&spec.lights) {
                let (diffuse, specular) = terrain.shade(point, normal, light, spec.specular);
                for (plane, a) in image.channels.iter_mut().zip(albedo) {
                    plane[p] = a * diffuse + specular;
                }
            }
            if let Some(ambient) = ambient.as_mut() {
                for c in 0..3 {
                    ambient.channels[c][p] = spec.ambient * SKY[c] * albedo[c] * (0.5 + 0.5 * normal[2]);
                }
            }
        }
    }
    Scene { fixtures, ambient }
}

struct Terrain {
    width: usize,
    height: usize,
    /// World units per pixel.
    scale: f32,
    heights: Vec<f32>,
    max_height: f32,
    albedo: Vec<[f32; 3]>,
}

impl Terrain {
    fn new(spec: &SceneSpec) -> Self {
        let (w, h) = (spec.width, spec.height);
        let scale = 1.0 / h as f32;
        let aspect = w as f32 / h as f32;
        let mut rng = Rng(spec.seed);
        let bumps: Vec<[f32; 4]> = (0..7)
            .map(|_| [rng.uniform() * aspect, rng.uniform(), 0.03 + 0.06 * rng.uniform(), 0.02 + 0.07 * rng.uniform()])
            .collect();
        let block = [0.45 * aspect, 0.4, 0.12 * aspect.min(1.5), 0.1];
        let noise: Vec<ValueNoise> = (0..3).map(|_| ValueNoise::new(&mut rng)).collect();
        let mut heights = vec![0.0; w * h];
        let mut albedo = vec![[0.0; 3]; w * h];
        for y in 0..h {
            for x in 0..w {
                let (u, v) = ((x as f32 + 0.5) * scale, (y as f32 + 0.5) * scale);
                let mut z = 0.0;
                for [bx, by, radius, height] in &bumps {
                    let d2 = (u - bx).powi(2) + (v - by).powi(2);
                    z += height * (-d2 / (2.0 * radius * radius)).exp();
                }
                let [cx, cy, half, top] = block;
                if (u - cx).abs() < half && (v - cy).abs() < half * 0.6 {
                    z = f32::max(z, top);
                }
                heights[y * w + x] = z;
                let checker = if ((u * 10.0).floor() + (v * 10.0).floor()) as i64 % 2 == 0 { 1.0 } else { 0.7 };
                albedo[y * w + x] = [0, 1, 2].map(|c| (0.12 + 0.78 * noise[c].at(u * 6.0, v * 6.0)) * checker);
            }
        }
        let max_height = heights.iter().cloned().fold(0.0, f32::max);
        Terrain { width: w, height: h, scale, heights, max_height, albedo }
    }

    fn albedo(&self, x: usize, y: usize) -> [f32; 3] {
        self.albedo[y * self.width + x]
    }

    fn point(&self, x: usize, y: usize) -> [f32; 3] {
        [(x as f32 + 0.5) * self.scale, (y as f32 + 0.5) * self.scale, self.heights[y * self.width + x]]
    }

    fn height_at_pixel(&self, x: isize, y: isize) -> f32 {
        let x = x.clamp(0, self.width as isize - 1) as usize;
        let y = y.clamp(0, self.height as isize - 1) as usize;
        self.heights[y * self.width + x]
    }

    /// Bilinear height at world (u, v).
    fn height_at(&self, u: f32, v: f32) -> f32 {
        let (fx, fy) = (u / self.scale - 0.5, v / self.scale - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as isize, y0 as isize);
        let top = self.height_at_pixel(x0, y0) * (1.0 - tx) + self.height_at_pixel(x0 + 1, y0) * tx;
        let bottom = self.height_at_pixel(x0, y0 + 1) * (1.0 - tx) + self.height_at_pixel(x0 + 1, y0 + 1) * tx;
        top * (1.0 - ty) + bottom * ty
    }

    fn normal(&self, x: usize, y: usize) -> [f32; 3] {
        let (x, y) = (x as isize, y as isize);
        let dx = (self.height_at_pixel(x + 1, y) - self.height_at_pixel(x - 1, y)) / (2.0 * self.scale);
        let dy = (self.height_at_pixel(x, y + 1) - self.height_at_pixel(x, y - 1)) / (2.0 * self.scale);
        normalise([-dx, -dy, 1.0])
    }

    /// Diffuse irradiance and white specular from one light, shadows included.
    fn shade(&self, point: [f32; 3], normal: [f32; 3], light: &PointLight, specular: f32) -> (f32, f32) {
        let to_light = [0, 1, 2].map(|i| light.position[i] - point[i]);
        let distance2 = dot(to_light, to_light);
        let l = normalise(to_light);
        let cos = dot(normal, l);
        if cos <= 0.0 || self.shadowed(point, to_light) {
            return (0.0, 0.0);
        }
        let irradiance = light.intensity * cos / distance2;
        let half = normalise([l[0], l[1], l[2] + 1.0]);
        let highlight = specular * dot(normal, half).max(0.0).powi(64) * light.intensity / distance2;
        (irradiance, highlight)
    }

    fn shadowed(&self, point: [f32; 3], to_light: [f32; 3]) -> bool {
        let span = to_light[0].hypot(to_light[1]);
        let steps = ((span / self.scale) * 2.0).ceil().max(1.0) as usize;
        for s in 1..=steps {
            let t = s as f32 / steps as f32;
            let z = point[2] + t * to_light[2];
            if z > self.max_height {
                return false;
            }
            if self.height_at(point[0] + t * to_light[0], point[1] + t * to_light[1]) > z + 1e-4 {
                return true;
            }
        }
        false
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn normalise(v: [f32; 3]) -> [f32; 3] {
    let n = dot(v, v).sqrt();
    v.map(|c| c / n)
}

/// Smooth value noise on an 8×8 periodic lattice, in [0, 1].
struct ValueNoise {
    lattice: [[f32; 8]; 8],
}

impl ValueNoise {
    fn new(rng: &mut Rng) -> Self {
        let mut lattice = [[0.0; 8]; 8];
        for row in &mut lattice {
            for v in row.iter_mut() {
                *v = rng.uniform();
            }
        }
        ValueNoise { lattice }
    }

    fn at(&self, u: f32, v: f32) -> f32 {
        let (x0, y0) = (u.floor(), v.floor());
        let smooth = |t: f32| t * t * (3.0 - 2.0 * t);
        let (tx, ty) = (smooth(u - x0), smooth(v - y0));
        let get = |x: f32, y: f32| self.lattice[(y as i64).rem_euclid(8) as usize][(x as i64).rem_euclid(8) as usize];
        let top = get(x0, y0) * (1.0 - tx) + get(x0 + 1.0, y0) * tx;
        let bottom = get(x0, y0 + 1.0) * (1.0 - tx) + get(x0 + 1.0, y0 + 1.0) * tx;
        top * (1.0 - ty) + bottom * ty
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixtures_cast_shadows_and_light_most_of_the_set() {
        let scene = render(&SceneSpec::two_fixtures(96, 64, 7));
        for image in &scene.fixtures {
            let g = &image.channels[1];
            let dark = g.iter().filter(|v| **v == 0.0).count();
            assert!(dark > 0, "no cast shadow");
            assert!(dark < g.len() / 3, "mostly dark: {dark}");
        }
    }

    #[test]
    fn compose_is_linear_in_the_colours() {
        let scene = render(&SceneSpec::two_fixtures(32, 16, 3));
        let a = compose(&scene, &[[1.0, 0.0, 0.0], [0.0; 3]], true, 1.0);
        let b = compose(&scene, &[[0.0; 3], [1.0, 0.0, 0.0]], true, 1.0);
        let ab = compose(&scene, &[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], true, 2.0);
        for p in 0..a.pixel_count() {
            let sum = 2.0 * (a.channels[0][p] + b.channels[0][p]);
            assert!((ab.channels[0][p] - sum).abs() <= 1e-6 * sum.abs().max(1.0));
        }
    }
}
