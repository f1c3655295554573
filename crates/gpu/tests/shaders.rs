//! Every WGSL file in `shaders/` is registered in the library and valid for naga after its
//! includes are resolved; the include mechanism resolves, deduplicates and refuses cycles.

use vistel_gpu::GpuError;
use vistel_gpu::shader::{self, SHADERS, ShaderFile};

#[test]
fn every_shader_file_is_registered_and_valid() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders");
    let mut on_disk: Vec<String> = std::fs::read_dir(dir)
        .expect("shaders/ exists")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    on_disk.sort();
    let mut registered: Vec<String> = SHADERS.iter().map(|s| s.name.to_string()).collect();
    registered.sort();
    assert_eq!(on_disk, registered, "shaders/ and vistel_gpu::shader::SHADERS differ");
    for s in SHADERS {
        let on_disk = std::fs::read_to_string(format!("{dir}/{}", s.name)).expect("readable");
        assert_eq!(on_disk, s.source, "{} is stale in the build", s.name);
        if let Err(e) = shader::validate(s.name) {
            panic!("{e}");
        }
    }
}

#[test]
fn includes_resolve_once_and_cycles_are_refused() {
    let files = [
        ShaderFile {
            name: "a.wgsl",
            source: "//! include \"common.wgsl\"\n//! include \"b.wgsl\"\nfn a() -> f32 { return b() + one(); }",
        },
        ShaderFile { name: "b.wgsl", source: "//! include \"common.wgsl\"\nfn b() -> f32 { return one(); }" },
        ShaderFile { name: "common.wgsl", source: "fn one() -> f32 { return 1.0; }" },
        ShaderFile { name: "loop1.wgsl", source: "//! include \"loop2.wgsl\"" },
        ShaderFile { name: "loop2.wgsl", source: "//! include \"loop1.wgsl\"" },
        ShaderFile { name: "missing.wgsl", source: "//! include \"nowhere.wgsl\"" },
    ];
    let a = shader::compose_from(&files, "a.wgsl").expect("composes");
    assert_eq!(a.matches("fn one()").count(), 1, "{a}");
    naga::front::wgsl::parse_str(&a).expect("composed source parses");
    assert!(matches!(shader::compose_from(&files, "loop1.wgsl"), Err(GpuError::IncludeCycle(_))));
    assert!(
        matches!(shader::compose_from(&files, "missing.wgsl"), Err(GpuError::UnknownShader(n)) if n == "nowhere.wgsl")
    );
    assert!(matches!(shader::validate("no-such.wgsl"), Err(GpuError::UnknownShader(_))));
}
