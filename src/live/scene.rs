//! The 3D scene: `foxglove.SceneUpdate` on `/vehicle/scene` and `foxglove.FrameTransform` on
//! `/tf`, in a fixed `world` frame (x, y on the road, z up, as the model's ground position and
//! yaw) and a `body` frame that follows the body (world -> body: ground position, CG height plus
//! heave, yaw, pitch, roll).
//!
//! The structs mirror the fields of Foxglove's well-known schemas of the same names (JSON
//! encoding: times as `{sec, nsec}`, enums as integers), so Foxglove's 3D panel draws them; their
//! JSON schemas are derived from the structs like the other topics'.
//!
//! What is drawn: the body as a box in `body` (red once a wheel lifts), the four wheels on the
//! road with an arrow up from each contact patch whose length is proportional to the wheel's
//! load (0.2 m per kN), and the trajectory so far as a line strip on the road, one point per
//! 0.1 s of model time (halved when it reaches 2000 points), re-sent every 0.5 s of model time.
//! On a road that is not flat and dry, the wheels stand on the road height under them, and the
//! road the front wheels have driven over is drawn under them as a ribbon, one band per track
//! at the road's height, coloured by its friction (grey at the tire data's own surface, blue
//! towards ice): a point per sample (at least 5 cm apart) over the last 30 m, re-sent every
//! 2.5 m. Its resolution is the distance between two samples (0.1 m at 36 km/h and 100 Hz).
//! Sizes other than the axle positions and tracks are a drawing, not the model's.

use super::LiveSample;
use crate::model::VehicleParams;
use schemars::JsonSchema;
use serde::Serialize;

/// Arrow length per newton of wheel load, m/N (0.2 m per kN).
pub const ARROW_M_PER_N: f64 = 2e-4;
/// Height of the CG above the road at rest in the drawing, m (the model has no ride height).
const CG_HEIGHT_M: f64 = 0.55;
/// Wheel radius in the drawing, m.
const WHEEL_RADIUS_M: f64 = 0.32;
/// Wheel width in the drawing, m.
const WHEEL_WIDTH_M: f64 = 0.22;
/// Body overhang ahead of the front and behind the rear axle in the drawing, m.
const OVERHANG_M: f64 = 0.8;
/// Model time between two trajectory points, s.
const TRAJECTORY_STEP_S: f64 = 0.1;
/// Trajectory points kept before halving.
const TRAJECTORY_MAX_POINTS: usize = 2000;
/// Model time between two re-sends of the trajectory, s.
const TRAJECTORY_PUBLISH_S: f64 = 0.5;
/// Least distance between two points of the road ribbon, m (a car at a standstill adds none).
const RIBBON_STEP_M: f64 = 0.05;
/// Length of the road ribbon behind the front wheels, m.
const RIBBON_LENGTH_M: f64 = 30.0;
/// Most points of the road ribbon per track (30 m at the least step).
const RIBBON_POINTS: usize = 600;
/// Distance between two re-sends of the road ribbon, m.
const RIBBON_PUBLISH_M: f64 = 2.5;
/// Width of each track of the ribbon, m (a tire's contact patch and some).
const RIBBON_WIDTH_M: f64 = 0.3;

/// A time (`time` in Foxglove's schemas).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Time {
    /// Seconds.
    pub sec: u32,
    /// Nanoseconds, 0 to 999999999.
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A duration (`duration` in Foxglove's schemas).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0 to 999999999.
    pub nsec: u32,
}

/// `foxglove.Vector3`, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Point3`, m.
pub type Point3 = Vector3;

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// The rotation of yaw `z` about z, then pitch `y` about the new y, then roll `x` about
    /// the new x (intrinsic z-y-x), rad.
    pub fn from_zyx(z: f64, y: f64, x: f64) -> Self {
        let (sz, cz) = (z / 2.0).sin_cos();
        let (sy, cy) = (y / 2.0).sin_cos();
        let (sx, cx) = (x / 2.0).sin_cos();
        Self {
            w: cz * cy * cx + sz * sy * sx,
            x: cz * cy * sx - sz * sy * cx,
            y: cz * sy * cx + sz * cy * sx,
            z: sz * cy * cx - cz * sy * sx,
        }
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `foxglove.Color`, each 0 to 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// `foxglove.ArrowPrimitive`: tail at the pose, pointing along its x axis.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ArrowPrimitive {
    /// Tail position and direction.
    pub pose: Pose,
    /// Shaft length, m.
    pub shaft_length: f64,
    /// Shaft diameter, m.
    pub shaft_diameter: f64,
    /// Head length, m.
    pub head_length: f64,
    /// Head diameter, m.
    pub head_diameter: f64,
    /// Color.
    pub color: Color,
}

/// `foxglove.CubePrimitive`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CubePrimitive {
    /// Center and orientation.
    pub pose: Pose,
    /// Size along each axis, m.
    pub size: Vector3,
    /// Color.
    pub color: Color,
}

/// `foxglove.CylinderPrimitive`: axis along the pose's z.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CylinderPrimitive {
    /// Center and orientation.
    pub pose: Pose,
    /// Size (diameters and length), m.
    pub size: Vector3,
    /// Bottom face scale.
    pub bottom_scale: f64,
    /// Top face scale.
    pub top_scale: f64,
    /// Color.
    pub color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Thickness, m (or px when scale invariant).
    pub thickness: f64,
    /// Thickness in pixels.
    pub scale_invariant: bool,
    /// Points, m.
    pub points: Vec<Point3>,
    /// Color of the whole line.
    pub color: Color,
    /// Per-point colors (empty: `color`).
    pub colors: Vec<Color>,
    /// Point indices (empty: all in order).
    pub indices: Vec<u32>,
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.SceneEntity`: primitives sharing one frame; replaces an entity of the same id.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// Identifier.
    pub id: String,
    /// Removed after this long (zero: kept until replaced).
    pub lifetime: Duration,
    /// Follows its frame as it moves.
    pub frame_locked: bool,
    /// Metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows.
    pub arrows: Vec<ArrowPrimitive>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres (none drawn).
    pub spheres: Vec<CubePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangles (none drawn).
    pub triangles: Vec<KeyValuePair>,
    /// Texts (none drawn).
    pub texts: Vec<KeyValuePair>,
    /// Models (none drawn).
    pub models: Vec<KeyValuePair>,
}

impl SceneEntity {
    fn new(timestamp: Time, frame_id: &str, id: &str) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: true,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneEntityDeletion`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneEntityDeletion {
    /// Deletes matching entities older than this.
    pub timestamp: Time,
    /// 0 matching id, 1 all.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The id for type 0.
    pub id: String,
}

/// `foxglove.SceneUpdate` (`/vehicle/scene`).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneUpdate {
    /// Entities to delete.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.FrameTransform` (`/tf`): the pose of the child frame in the parent frame.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Child origin in the parent frame, m.
    pub translation: Vector3,
    /// Child orientation in the parent frame.
    pub rotation: Quaternion,
}

/// What the drawing takes from the vehicle: axle positions and tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// CG to front axle, m.
    pub cg_to_front_m: f64,
    /// CG to rear axle, m.
    pub cg_to_rear_m: f64,
    /// Half track front, m.
    pub half_track_front_m: f64,
    /// Half track rear, m.
    pub half_track_rear_m: f64,
}

impl Geometry {
    /// The geometry of `params`.
    pub fn of(params: &VehicleParams) -> Self {
        Self {
            cg_to_front_m: params.body.cg_to_front_axle_m,
            cg_to_rear_m: params.body.cg_to_rear_axle_m,
            half_track_front_m: params.front.half_track_m,
            half_track_rear_m: params.rear.half_track_m,
        }
    }

    /// Wheel centres in the vehicle's ground frame (x forward, y left), FL, FR, RL, RR, m.
    fn wheels(&self) -> [(f64, f64); 4] {
        [
            (self.cg_to_front_m, self.half_track_front_m),
            (self.cg_to_front_m, -self.half_track_front_m),
            (-self.cg_to_rear_m, self.half_track_rear_m),
            (-self.cg_to_rear_m, -self.half_track_rear_m),
        ]
    }
}

const BODY: Color = Color {
    r: 0.25,
    g: 0.5,
    b: 0.9,
    a: 0.7,
};
const LIFTED: Color = Color {
    r: 0.9,
    g: 0.15,
    b: 0.1,
    a: 0.8,
};
const WHEEL: Color = Color {
    r: 0.12,
    g: 0.12,
    b: 0.12,
    a: 1.0,
};
const LOAD: Color = Color {
    r: 0.1,
    g: 0.8,
    b: 0.3,
    a: 1.0,
};
const TRACK: Color = Color {
    r: 1.0,
    g: 0.75,
    b: 0.1,
    a: 1.0,
};

/// The ribbon's colour at friction `mu` (a fraction of the tire data's surface): grey at 1,
/// blue at 0.
fn road_color(mu: f64) -> Color {
    let m = mu.clamp(0.0, 1.0);
    Color {
        r: 0.45 * m,
        g: 0.45 * m + 0.35 * (1.0 - m),
        b: 0.45 * m + 0.95 * (1.0 - m),
        a: 1.0,
    }
}

/// The road the front wheels have driven over: per track (left, right) its points at the
/// road's height and their colours, oldest first.
#[derive(Default)]
struct Ribbon {
    tracks: [Vec<Point3>; 2],
    colors: [Vec<Color>; 2],
    /// The distance of each point, m.
    distance: Vec<f64>,
    next_point_m: f64,
    next_publish_m: f64,
    /// A road that is not flat and dry has been seen (a flat, dry road draws no ribbon).
    seen: bool,
}

/// Builds the scene of each sample; keeps the trajectory.
pub struct Scene {
    geometry: Geometry,
    trajectory: Vec<Point3>,
    stride: f64,
    next_point_s: f64,
    next_publish_s: f64,
    ribbon: Ribbon,
}

impl Scene {
    /// A scene of a vehicle of `geometry`, with no trajectory yet.
    pub fn new(geometry: Geometry) -> Self {
        Self {
            geometry,
            trajectory: Vec::with_capacity(TRAJECTORY_MAX_POINTS),
            stride: TRAJECTORY_STEP_S,
            next_point_s: f64::NEG_INFINITY,
            next_publish_s: f64::NEG_INFINITY,
            ribbon: Ribbon {
                next_point_m: f64::NEG_INFINITY,
                next_publish_m: f64::NEG_INFINITY,
                ..Ribbon::default()
            },
        }
    }

    /// The scene update and the body's transform at sample `s`, stamped `log_time_ns`.
    pub fn update(&mut self, s: &LiveSample, log_time_ns: u64) -> (SceneUpdate, FrameTransform) {
        let o = &s.out;
        let t = Time::from_ns(log_time_ns);
        if s.time_s >= self.next_point_s {
            if self.trajectory.len() == TRAJECTORY_MAX_POINTS {
                // Keep every other point and space the next ones twice as far.
                let mut k = 0;
                self.trajectory.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2.0;
            }
            self.trajectory.push(Vector3 {
                x: o.x,
                y: o.y,
                z: 0.01,
            });
            self.next_point_s = s.time_s + self.stride;
        }
        let lifted = o.wheel_lifted();
        let any_lifted = lifted.iter().any(|&l| l);

        let tf = FrameTransform {
            timestamp: t,
            parent_frame_id: "world".into(),
            child_frame_id: "body".into(),
            translation: Vector3 {
                x: o.x,
                y: o.y,
                z: CG_HEIGHT_M + o.heave,
            },
            // Pitch positive nose up is a negative rotation about y (x forward, z up).
            rotation: Quaternion::from_zyx(o.yaw, -o.pitch, o.roll),
        };

        let g = &self.geometry;
        let mut body = SceneEntity::new(t, "body", "body");
        body.cubes.push(CubePrimitive {
            pose: Pose {
                position: Vector3 {
                    x: (g.cg_to_front_m - g.cg_to_rear_m) / 2.0,
                    y: 0.0,
                    z: 0.1,
                },
                orientation: Quaternion::IDENTITY,
            },
            size: Vector3 {
                x: g.cg_to_front_m + g.cg_to_rear_m + 2.0 * OVERHANG_M,
                y: 2.0 * g.half_track_front_m.max(g.half_track_rear_m),
                z: 0.9,
            },
            color: if any_lifted { LIFTED } else { BODY },
        });

        let mut wheels = SceneEntity::new(t, "world", "wheels");
        let (sin, cos) = o.yaw.sin_cos();
        // A cylinder's axis is its z: turned to the wheel's axle (y), then yawed.
        let axle = Quaternion::from_zyx(o.yaw, 0.0, std::f64::consts::FRAC_PI_2);
        // An arrow points along its x: pitched to point up.
        let up = Quaternion::from_zyx(0.0, -std::f64::consts::FRAC_PI_2, 0.0);
        let contacts = g
            .wheels()
            .map(|(wx, wy)| (o.x + wx * cos - wy * sin, o.y + wx * sin + wy * cos));
        for (k, (x, y)) in contacts.into_iter().enumerate() {
            let road = o.road_height[k];
            wheels.cylinders.push(CylinderPrimitive {
                pose: Pose {
                    position: Vector3 {
                        x,
                        y,
                        z: road + WHEEL_RADIUS_M,
                    },
                    orientation: axle,
                },
                size: Vector3 {
                    x: 2.0 * WHEEL_RADIUS_M,
                    y: 2.0 * WHEEL_RADIUS_M,
                    z: WHEEL_WIDTH_M,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: WHEEL,
            });
            wheels.arrows.push(ArrowPrimitive {
                pose: Pose {
                    position: Vector3 { x, y, z: road },
                    orientation: up,
                },
                shaft_length: o.wheel_load[k].max(0.0) * ARROW_M_PER_N,
                shaft_diameter: 0.06,
                head_length: 0.1,
                head_diameter: 0.14,
                color: if lifted[k] { LIFTED } else { LOAD },
            });
        }

        let mut entities = vec![body, wheels];
        if s.time_s >= self.next_publish_s {
            self.next_publish_s = s.time_s + TRAJECTORY_PUBLISH_S;
            let mut track = SceneEntity::new(t, "world", "trajectory");
            track.lines.push(LinePrimitive {
                kind: 0,
                pose: Pose {
                    position: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::IDENTITY,
                },
                thickness: 0.08,
                scale_invariant: false,
                points: self.trajectory.clone(),
                color: TRACK,
                colors: Vec::new(),
                indices: Vec::new(),
            });
            entities.push(track);
        }
        if let Some(ribbon) = self.ribbon.update(o, &contacts, t) {
            entities.push(ribbon);
        }
        (
            SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
            tf,
        )
    }
}

impl Ribbon {
    /// Adds the front wheels' contact points (`contacts`, FL and FR first) when the car has
    /// moved on by a step; the ribbon entity when it is due.
    fn update(
        &mut self,
        o: &crate::model::Outputs,
        contacts: &[(f64, f64); 4],
        t: Time,
    ) -> Option<SceneEntity> {
        self.seen |= o.road_height.iter().any(|&h| h != 0.0) || o.road_mu.iter().any(|&m| m != 1.0);
        if !self.seen {
            return None;
        }
        if o.distance >= self.next_point_m {
            let old = self
                .distance
                .iter()
                .take_while(|&&d| d < o.distance - RIBBON_LENGTH_M)
                .count()
                .max((self.distance.len() + 1).saturating_sub(RIBBON_POINTS));
            self.distance.drain(..old);
            self.distance.push(o.distance);
            for k in 0..2 {
                self.tracks[k].drain(..old);
                self.colors[k].drain(..old);
                let (x, y) = contacts[k];
                self.tracks[k].push(Vector3 {
                    x,
                    y,
                    z: o.road_height[k],
                });
                self.colors[k].push(road_color(o.road_mu[k]));
            }
            self.next_point_m = o.distance + RIBBON_STEP_M;
        }
        if o.distance < self.next_publish_m {
            return None;
        }
        self.next_publish_m = o.distance + RIBBON_PUBLISH_M;
        let mut road = SceneEntity::new(t, "world", "road");
        for k in 0..2 {
            road.lines.push(LinePrimitive {
                kind: 0,
                pose: Pose {
                    position: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::IDENTITY,
                },
                thickness: RIBBON_WIDTH_M,
                scale_invariant: false,
                points: self.tracks[k].clone(),
                color: road_color(1.0),
                colors: self.colors[k].clone(),
                indices: Vec::new(),
            });
        }
        Some(road)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: &Quaternion, v: [f64; 3]) -> [f64; 3] {
        // v' = q v q*
        let (w, x, y, z) = (q.w, q.x, q.y, q.z);
        let m = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn rotations_follow_the_models_signs() {
        let a = 0.3f64;
        // Roll positive: the left side (+y) goes up (+z).
        let q = Quaternion::from_zyx(0.0, 0.0, a);
        assert!(close(rotate(&q, [0.0, 1.0, 0.0]), [0.0, a.cos(), a.sin()]));
        // Pitch positive nose up: the tf's -pitch about y lifts +x.
        let q = Quaternion::from_zyx(0.0, -a, 0.0);
        assert!(close(rotate(&q, [1.0, 0.0, 0.0]), [a.cos(), 0.0, a.sin()]));
        // Yaw positive turns +x towards +y.
        let q = Quaternion::from_zyx(a, 0.0, 0.0);
        assert!(close(rotate(&q, [1.0, 0.0, 0.0]), [a.cos(), a.sin(), 0.0]));
        // Yaw applies last: a rolled, yawed body's x axis stays level.
        let q = Quaternion::from_zyx(a, 0.0, 0.2);
        assert!(close(rotate(&q, [1.0, 0.0, 0.0]), [a.cos(), a.sin(), 0.0]));
        // The arrows' rotation points them up.
        let q = Quaternion::from_zyx(0.0, -std::f64::consts::FRAC_PI_2, 0.0);
        assert!(close(rotate(&q, [1.0, 0.0, 0.0]), [0.0, 0.0, 1.0]));
    }

    /// The field names of Foxglove's schemas of the same names (foxglove/schemas).
    #[test]
    fn the_schemas_have_foxgloves_field_names() {
        let topics = crate::live::messages::topics();
        let schema = |topic: &str| -> serde_json::Value {
            let t = topics.iter().find(|t| t.topic == topic).unwrap();
            serde_json::from_slice(&t.schema).unwrap()
        };
        let keys = |v: &serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v["properties"]
                .as_object()
                .unwrap()
                .keys()
                .cloned()
                .collect();
            k.sort();
            k
        };
        let sorted = |v: &[&str]| -> Vec<String> {
            let mut k: Vec<String> = v.iter().map(|s| s.to_string()).collect();
            k.sort();
            k
        };
        let tf = schema("/tf");
        assert_eq!(
            keys(&tf),
            sorted(&[
                "timestamp",
                "parent_frame_id",
                "child_frame_id",
                "translation",
                "rotation"
            ])
        );
        assert_eq!(
            keys(&tf["properties"]["timestamp"]),
            sorted(&["sec", "nsec"])
        );
        assert_eq!(
            keys(&tf["properties"]["rotation"]),
            sorted(&["x", "y", "z", "w"])
        );
        let scene = schema("/vehicle/scene");
        assert_eq!(keys(&scene), sorted(&["deletions", "entities"]));
        let entity = &scene["properties"]["entities"]["items"];
        assert_eq!(
            keys(entity),
            sorted(&[
                "timestamp",
                "frame_id",
                "id",
                "lifetime",
                "frame_locked",
                "metadata",
                "arrows",
                "cubes",
                "spheres",
                "cylinders",
                "lines",
                "triangles",
                "texts",
                "models",
            ])
        );
        let item = |k: &str| &entity["properties"][k]["items"];
        assert_eq!(
            keys(item("arrows")),
            sorted(&[
                "pose",
                "shaft_length",
                "shaft_diameter",
                "head_length",
                "head_diameter",
                "color"
            ])
        );
        assert_eq!(keys(item("cubes")), sorted(&["pose", "size", "color"]));
        assert_eq!(
            keys(item("cylinders")),
            sorted(&["pose", "size", "bottom_scale", "top_scale", "color"])
        );
        assert_eq!(
            keys(item("lines")),
            sorted(&[
                "type",
                "pose",
                "thickness",
                "scale_invariant",
                "points",
                "color",
                "colors",
                "indices",
            ])
        );
        assert_eq!(
            keys(&item("cubes")["properties"]["color"]),
            sorted(&["r", "g", "b", "a"])
        );
        // Inlined: no references for a viewer to resolve.
        assert!(!String::from_utf8_lossy(&topics[5].schema).contains("$ref"));
    }

    #[test]
    fn the_trajectory_stays_bounded_and_spans_the_run() {
        let mut scene = Scene::new(Geometry::of(&VehicleParams::paper()));
        let mut s = LiveSample {
            tick: 0,
            now_ns: 0,
            time_s: 0.0,
            out: Default::default(),
            inputs: crate::model::Inputs::new(crate::model::BarMode::Passive, 20.0),
            steer_command: 0.0,
            mode: 1,
            steer_timed_out: false,
            faults: crate::bus::FaultBits::NONE,
            rejected: [0; 7],
            overrun: false,
            lateness_ns: 0,
        };
        let mut last = None;
        // 1000 s at 100 Hz, moving 1 m per sample along x.
        for k in 0..100_000u64 {
            s.tick = k;
            s.time_s = k as f64 * 0.01;
            s.out.x = k as f64;
            s.out.wheel_load = [4000.0, 3000.0, 0.0, 3500.0];
            let (u, _) = scene.update(&s, k * 10_000_000);
            if let Some(e) = u.entities.iter().find(|e| e.id == "trajectory") {
                last = Some(e.lines[0].points.clone());
            }
            if k == 0 {
                let arrows = &u.entities[1].arrows;
                assert_eq!(arrows[0].shaft_length, 4000.0 * ARROW_M_PER_N);
                assert_eq!(arrows[2].shaft_length, 0.0);
            }
        }
        let points = last.unwrap();
        assert!(points.len() <= TRAJECTORY_MAX_POINTS);
        assert!(points.len() > TRAJECTORY_MAX_POINTS / 2);
        assert_eq!(points[0].x, 0.0);
        assert!(
            points.last().unwrap().x > 99_000.0,
            "the last re-send reaches the end"
        );
    }
}
