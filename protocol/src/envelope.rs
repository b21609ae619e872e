//! Small helpers over the generated envelope type.

use crate::pb::envelope::Body;

/// Name of an envelope body's variant, for log lines and error messages.
pub fn body_name(body: Option<&Body>) -> &'static str {
    match body {
        None => "empty",
        Some(Body::Hello(_)) => "Hello",
        Some(Body::Welcome(_)) => "Welcome",
        Some(Body::Error(_)) => "Error",
        Some(Body::Frame(_)) => "Frame",
        Some(Body::SetStreamSettings(_)) => "SetStreamSettings",
        Some(Body::Ack(_)) => "Ack",
        Some(Body::Ping(_)) => "Ping",
        Some(Body::Pong(_)) => "Pong",
        Some(Body::GetConfig(_)) => "GetConfig",
        Some(Body::ConfigReply(_)) => "ConfigReply",
        Some(Body::SetConfig(_)) => "SetConfig",
        Some(Body::SaveConfig(_)) => "SaveConfig",
        Some(Body::ReloadConfig(_)) => "ReloadConfig",
        Some(Body::RevertConfig(_)) => "RevertConfig",
        Some(Body::SetPaused(_)) => "SetPaused",
        Some(Body::ListProfiles(_)) => "ListProfiles",
        Some(Body::ProfileList(_)) => "ProfileList",
        Some(Body::SaveProfile(_)) => "SaveProfile",
        Some(Body::LoadProfile(_)) => "LoadProfile",
        Some(Body::ApplySections(_)) => "ApplySections",
        Some(Body::CaptureFrame(_)) => "CaptureFrame",
        Some(Body::CaptureReply(_)) => "CaptureReply",
        Some(Body::DiffProfiles(_)) => "DiffProfiles",
        Some(Body::ProfileDiff(_)) => "ProfileDiff",
        Some(Body::GetPixels(_)) => "GetPixels",
        Some(Body::Pixels(_)) => "Pixels",
        Some(Body::Odometry(_)) => "Odometry",
        Some(Body::SetPose(_)) => "SetPose",
        Some(Body::StartRecording(_)) => "StartRecording",
        Some(Body::StopRecording(_)) => "StopRecording",
        Some(Body::RecordingReply(_)) => "RecordingReply",
        Some(Body::ReplayControl(_)) => "ReplayControl",
        Some(Body::ReplayReply(_)) => "ReplayReply",
        Some(Body::GetCostmap(_)) => "GetCostmap",
        Some(Body::Costmap(_)) => "Costmap",
        Some(Body::GetField(_)) => "GetField",
        Some(Body::FieldReply(_)) => "FieldReply",
        Some(Body::Relocalise(_)) => "Relocalise",
    }
}
