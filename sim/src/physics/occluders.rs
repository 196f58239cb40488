//! Moving occluders (pedestrian, van: the paper's dynamic-objects trial, §V) as kinematic
//! Rapier bodies that follow their scripted paths from the scene file. They push the
//! robot if it is in the way and are never pushed back; the renderer draws them at the
//! same poses ([`Occluders::poses`]).

use qualnav_scenes::{Occluder, OccluderPose, OccluderShape, Scene};
use rapier3d::prelude::*;

/// The occluders of one scene and their bodies, in scene order.
#[derive(Clone, Debug, Default)]
pub struct Occluders {
    specs: Vec<Occluder>,
    bodies: Vec<RigidBodyHandle>,
}

fn body_pose(spec: &Occluder, pose: &OccluderPose) -> Pose {
    let p = pose.position_m;
    Pose::from_parts(
        // The body frame sits at the centre of the shape, half its height above the
        // bottom face the scene's pose names.
        Vector::new(
            p[0] as f32,
            p[1] as f32,
            (p[2] + 0.5 * spec.size_m[2]) as f32,
        ),
        Rotation::from_rotation_z(pose.yaw_deg.to_radians() as f32),
    )
}

impl Occluders {
    /// Makes a kinematic body for each occluder of `scene`, at its pose at `time_s`.
    pub fn build(scene: &Scene, world: &mut PhysicsWorld, time_s: f64) -> Result<Self, String> {
        let mut bodies = Vec::with_capacity(scene.occluders.len());
        for (i, spec) in scene.occluders.iter().enumerate() {
            let [a, b, h] = spec.size_m;
            if !(a > 0.0 && b > 0.0 && h > 0.0) {
                return Err(format!("occluder[{i}].size_m: sizes must be > 0"));
            }
            let shape = match spec.shape {
                OccluderShape::Box => {
                    ColliderBuilder::cuboid((0.5 * a) as f32, (0.5 * b) as f32, (0.5 * h) as f32)
                }
                OccluderShape::Cylinder => {
                    ColliderBuilder::cylinder((0.5 * h) as f32, (0.5 * a) as f32)
                        .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                }
            };
            let pose = body_pose(spec, &spec.pose_at(time_s));
            let body = world.bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(pose)
                    .build(),
            );
            world.colliders.insert_with_parent(
                shape.friction(0.5).build(),
                body,
                &mut world.bodies,
            );
            bodies.push(body);
        }
        Ok(Occluders {
            specs: scene.occluders.clone(),
            bodies,
        })
    }

    /// Sets each body's target for the step that ends at `time_s` (Rapier moves a
    /// kinematic body there during the step, with the matching velocity, so contacts
    /// see it moving).
    pub fn drive(&self, world: &mut PhysicsWorld, time_s: f64) {
        for (spec, body) in self.specs.iter().zip(&self.bodies) {
            let pose = body_pose(spec, &spec.pose_at(time_s));
            if let Some(b) = world.bodies.get_mut(*body) {
                b.set_next_kinematic_position(pose);
            }
        }
    }

    /// Scripted poses at `time_s`, scene order (what the renderer draws).
    pub fn poses(&self, time_s: f64) -> Vec<OccluderPose> {
        self.specs.iter().map(|s| s.pose_at(time_s)).collect()
    }

    /// The bodies, scene order.
    pub fn bodies(&self) -> &[RigidBodyHandle] {
        &self.bodies
    }

    pub fn len(&self) -> usize {
        self.specs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }
}
