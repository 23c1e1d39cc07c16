//! [`Command`]: a client message that passed every check that needs no session state.

use glam::{Quat, Vec3};
use twill_proto::v1 as pb;
use twill_sim::{Collider, Cut, Draft, Edge, FabricSpec, Model, PinWhich, Wind};

/// A collider as a command names it: a shape, or one of the session's
/// bodies by name, placed (resolved against the session's bodies when
/// the command is applied).
#[derive(Clone, Debug, PartialEq)]
pub enum ColliderSpec {
    Shape(Collider),
    Body {
        name: String,
        translation: Vec3,
        rotation: Quat,
        thickness_m: f32,
        friction: f32,
    },
}

/// A pin command, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct PinCmd {
    pub fabric: u32,
    pub s: u32,
    pub t: u32,
    pub which: PinWhich,
    pub target: Option<Vec3>,
    pub edge: Option<Edge>,
}

/// How a fabric is to be created, checked except for session limits.
#[derive(Clone, Debug, PartialEq)]
pub struct CreateCmd {
    pub name: String,
    pub preset: String,
    pub model: Model,
    pub spec: FabricSpec,
    pub pin_edge: Option<Edge>,
    /// Self- and fabric-on-fabric contact, when on.
    pub contact: Option<super::ContactSpec>,
    /// What reading its weave accepted leniently (for the Ack).
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum WeaveEdit {
    /// A new draft; `keep_colours`: the weave was generated (plain, twill...),
    /// so the fabric keeps its yarn colours.
    Replace {
        draft: Draft,
        keep_colours: bool,
        /// What reading it accepted leniently (for the Ack).
        warnings: Vec<String>,
    },
    Region {
        s0: u32,
        t0: u32,
        width: u32,
        height: u32,
        warp_up: Vec<u8>,
    },
}

/// Link indices as sent (numbered as the proto's header says); the session
/// turns them into links of a fabric of known size.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinkIndices {
    pub weft: Vec<u32>,
    pub warp: Vec<u32>,
    pub seam: Vec<u32>,
}

/// A geometry subscription's level-of-detail settings, checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeometrySub {
    pub lod: twill_sim::tessellate::Lod,
    pub ribbons: bool,
}

/// A command that passed every check that needs no session state.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    CreateFabric(Box<CreateCmd>),
    RemoveFabric(u32),
    SetWind(Wind),
    Pin(PinCmd),
    MovePin {
        fabric: u32,
        pin: u32,
        target: Vec3,
    },
    Unpin {
        fabric: u32,
        pins: Vec<u32>,
    },
    Cut {
        fabric: u32,
        cut: Cut,
    },
    TearLinks {
        fabric: u32,
        links: LinkIndices,
    },
    Mend {
        fabric: u32,
        links: LinkIndices,
    },
    EditWeave {
        fabric: u32,
        edit: WeaveEdit,
    },
    AddCollider(ColliderSpec),
    MoveCollider(u32, ColliderSpec),
    RemoveCollider(u32),
    Reset(Option<u32>),
    Pause,
    Resume,
    Step(u32),
    SetTickRate(f32),
    Camera {
        eye: Vec3,
        target: Vec3,
        fov_y_rad: f32,
    },
    Subscribe {
        fabrics: Vec<u32>,
        rate_hz: f32,
        geometry: Option<GeometrySub>,
        /// Garments' fit maps with their frames.
        fit_map: bool,
    },
    Unsubscribe {
        fabrics: Vec<u32>,
    },
    AttachRerun(RerunAttach),
    DetachRerun,
    AddBody(BodyUpload),
    RemoveBody(String),
    SetContact {
        fabric: u32,
        contact: Option<super::ContactSpec>,
    },
    /// Re-pose collider `id`'s body.
    PoseBody(u32, super::PoseSpec),
}

/// A body file read, repaired and gridded (see `api/body.rs`).
#[derive(Clone, Debug, PartialEq)]
pub struct BodyUpload {
    pub body: std::sync::Arc<twill_sim::Body>,
    /// Its skin, where the file had one (`PoseBody.joints`).
    pub skin: Option<std::sync::Arc<twill_sim::body::Skin>>,
    /// The repairs made, for the Ack.
    pub warnings: Vec<String>,
}

/// Where `AttachRerun` sends the stream, as the client named it (the session
/// resolves it against its configuration).
#[derive(Clone, Debug, PartialEq)]
pub enum RerunWhere {
    Connect(String),
    ServePort(u16),
    SaveFile(String),
}

#[derive(Clone, Debug, PartialEq)]
pub struct RerunAttach {
    pub target: RerunWhere,
    pub options: twill_rerun::Options,
}

impl Command {
    /// Whether a viewer may send it: only what changes its own stream.
    /// What validating it read leniently, for its Ack.
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Command::CreateFabric(c) => c.warnings.clone(),
            Command::EditWeave {
                edit: WeaveEdit::Replace { warnings, .. },
                ..
            } => warnings.clone(),
            Command::AddBody(b) => b.warnings.clone(),
            _ => Vec::new(),
        }
    }

    pub fn viewer_may(&self) -> bool {
        matches!(
            self,
            Command::Camera { .. } | Command::Subscribe { .. } | Command::Unsubscribe { .. }
        )
    }

    /// Whether other clients hear of it as an event (edits do; a client's
    /// own camera and subscriptions do not).
    pub fn is_shared(&self) -> bool {
        !self.viewer_may()
    }

    /// Whether a saved session journals it for replay: edits of the
    /// simulation do; a Rerun stream is the instance's, not the session's.
    pub fn is_journaled(&self) -> bool {
        self.is_shared() && !matches!(self, Command::AttachRerun(_) | Command::DetachRerun)
    }
}

/// [`Command::viewer_may`], told from the decoded message before it is
/// validated (so a viewer's WIF is never parsed).
pub fn viewer_may_send(msg: &pb::ClientMessage) -> bool {
    use pb::client_message::Command as C;
    matches!(
        msg.command,
        Some(C::Camera(_) | C::Subscribe(_) | C::Unsubscribe(_)) | None
    )
}
