//! `strata bench --device-costs`: what the device charges for the ways a shader can give
//! every lane of a subgroup the same words (the raster's problem with each tile-list entry,
//! raster.wgsl `test_list`) and for a lane's stores of its own words (a pixel's mean: as
//! scalars, a vector or a texel), and whether work that a branch skips still costs. The
//! raster's design rests on these numbers (on llvmpipe a storage load whose address is not a
//! constant runs lane by lane; an `if` runs masked even when no lane takes it), so they are
//! measured here rather than remembered. Every kernel folds the same entries in the same
//! order, and each result (a fold, or the words a store kernel left) is checked against the
//! host's before its time is printed.

use std::time::Instant;

use strata::gpu::GpuContext;
use strata::{Error, Result};
use wgpu::util::DeviceExt;

const SHADER: &str = include_str!("device_costs.wgsl");
/// Where the kernels that need subgroup operations begin in `SHADER`.
const SUBGROUP_PART: &str = "// -- subgroups --";
const ENTRY_WORDS: u64 = 16;
const TEXELS_PER_ENTRY: u32 = 4;
const TEXTURE_WIDTH: u32 = 1024;
const WORKGROUP: u32 = 64;
const WORKGROUPS: u32 = 256;
/// Entries in the table the kernels read (256 KiB: it stays in a CPU's L2).
const TABLE_ENTRIES: u32 = 4096;
/// Upper bound of `--cost-entries`: each invocation's loop stays far below llvmpipe's
/// 65 535 iterations (the branch kernels make 17 iterations per entry).
pub const MAX_ENTRIES: u32 = 2048;

/// Where a kernel leaves its results: one fold per invocation, or the four words it stored
/// last in each half of the store buffer or the store texture.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Output {
    Folds,
    Stores,
    Texels,
}

/// A kernel: entry point, what it measures, whether it needs subgroups, where it writes.
struct Kernel {
    entry: &'static str,
    what: &'static str,
    subgroups: bool,
    output: Output,
}

impl Kernel {
    /// Words each pass of the kernel's loop moves per lane: an entry's, or a store's four.
    fn words_per_pass(&self) -> u64 {
        match self.output {
            Output::Folds => ENTRY_WORDS,
            Output::Stores | Output::Texels => 4,
        }
    }
}

const KERNELS: [Kernel; 13] = [
    Kernel {
        entry: "baseline",
        what: "loop and fold only (words loaded once)",
        subgroups: false,
        output: Output::Folds,
    },
    Kernel {
        entry: "lane_loads",
        what: "every lane loads the entry from storage",
        subgroups: false,
        output: Output::Folds,
    },
    Kernel {
        entry: "workgroup_memory",
        what: "block in workgroup memory, read by all",
        subgroups: false,
        output: Output::Folds,
    },
    Kernel {
        entry: "texel_fetch",
        what: "every lane fetches the entry's texels",
        subgroups: false,
        output: Output::Folds,
    },
    Kernel {
        entry: "scalar_stores",
        what: "each lane stores 4 words, one at a time",
        subgroups: false,
        output: Output::Stores,
    },
    Kernel {
        entry: "vector_stores",
        what: "each lane stores 4 words as one vec4",
        subgroups: false,
        output: Output::Stores,
    },
    Kernel {
        entry: "texel_stores",
        what: "each lane stores 4 words as one texel",
        subgroups: false,
        output: Output::Texels,
    },
    Kernel {
        entry: "shuffles",
        what: "one load per lane, shared by shuffles",
        subgroups: true,
        output: Output::Folds,
    },
    Kernel {
        entry: "texel_shuffles",
        what: "one texel fetch per lane, shared by shuffles",
        subgroups: true,
        output: Output::Folds,
    },
    Kernel {
        entry: "branch_taken",
        what: "+16 folds under an if all lanes take",
        subgroups: true,
        output: Output::Folds,
    },
    Kernel {
        entry: "branch_skipped",
        what: "the same if, taken by no lane",
        subgroups: true,
        output: Output::Folds,
    },
    Kernel {
        entry: "loop_taken",
        what: "+16 folds as a loop of 16 passes",
        subgroups: true,
        output: Output::Folds,
    },
    Kernel {
        entry: "loop_skipped",
        what: "the same loop, of 0 passes in every lane",
        subgroups: true,
        output: Output::Folds,
    },
];

fn rotl5(x: u32) -> u32 {
    x.rotate_left(5)
}

/// device_costs.wgsl `fold`.
fn fold(acc: u32, a: [u32; 4], b: [u32; 4], c: [u32; 4], d: [u32; 4]) -> u32 {
    let lane = |i: usize| (a[i] ^ rotl5(b[i])).wrapping_add(c[i] ^ rotl5(d[i]));
    let sum = (0..4).fold(0u32, |s, i| s.wrapping_add(lane(i)));
    rotl5(acc) ^ sum
}

fn xor(v: [u32; 4], k: u32) -> [u32; 4] {
    v.map(|x| x ^ k)
}

/// device_costs.wgsl `entry_index`.
fn entry_index(workgroup: u32, j: u32) -> u32 {
    (workgroup * 7 + j) & (TABLE_ENTRIES - 1)
}

/// The entries' words the kernels read: a pseudo-random table, the same for the same seed.
fn random_table(seed: u64, stream: u64) -> Vec<[u32; 4]> {
    let mut rng = strata::sampling::Pcg32::new(seed, stream);
    (0..TABLE_ENTRIES * TEXELS_PER_ENTRY)
        .map(|_| std::array::from_fn(|_| rng.next_u32()))
        .collect()
}

/// What every invocation of `workgroup` must hold after kernel `entry`.
fn host_fold(entry: &str, table: &[[u32; 4]], workgroup: u32, entries: u32) -> u32 {
    let word = |e: u32, w: u32| table[(e * TEXELS_PER_ENTRY + w) as usize];
    let e0 = entry_index(workgroup, 0);
    let [a, b, c, d] = [0, 1, 2, 3].map(|w| word(e0, w));
    let mut acc = 0u32;
    for j in 0..entries {
        acc = match entry {
            "baseline" | "branch_skipped" => fold(acc, xor(a, j), b, c, d),
            // A loop of no passes leaves `inner` = acc, and acc ^ acc = 0.
            "loop_skipped" => 0,
            "branch_taken" | "loop_taken" => {
                let acc = fold(acc, xor(a, j), b, c, d);
                let inner = (0..16).fold(acc, |inner, i| fold(inner, a, xor(b, i), c, d));
                acc ^ inner
            }
            _ => {
                let e = entry_index(workgroup, j);
                fold(acc, word(e, 0), word(e, 1), word(e, 2), word(e, 3))
            }
        };
    }
    acc
}

/// What a store kernel leaves for an invocation of `workgroup` in each half of its output:
/// the baseline's fold after the last pass of that parity, plus (0, 1, 2, 3), or zeros where
/// no pass wrote (a single entry leaves the second half alone).
fn host_stores(table: &[[u32; 4]], workgroup: u32, entries: u32) -> [[u32; 4]; 2] {
    let word = |w: u32| table[(entry_index(workgroup, 0) * TEXELS_PER_ENTRY + w) as usize];
    let [a, b, c, d] = [0, 1, 2, 3].map(word);
    let mut halves = [[0u32; 4]; 2];
    let mut acc = 0u32;
    for j in 0..entries {
        acc = fold(acc, xor(a, j), b, c, d);
        halves[(j & 1) as usize] = std::array::from_fn(|i| acc.wrapping_add(i as u32));
    }
    halves
}

/// One kernel's result: best wall time of its runs.
struct Timing {
    kernel: &'static Kernel,
    best_ms: f64,
}

/// Runs every kernel `repeat` times after one warm-up run (which also compiles it), checks
/// its folds, and prints the table.
pub fn run(adapter: Option<&str>, entries: u32, repeat: u32) -> Result<()> {
    if entries == 0 || entries > MAX_ENTRIES {
        return Err(Error::bad_input(format!(
            "--cost-entries {entries}: must be 1 … {MAX_ENTRIES}"
        )));
    }
    let ctx = GpuContext::new(adapter)?;
    let device = &ctx.device;
    let subgroups = device.features().contains(wgpu::Features::SUBGROUP);
    let source = if subgroups {
        SHADER
    } else {
        SHADER.split(SUBGROUP_PART).next().unwrap_or(SHADER)
    };
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("strata.device_costs"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });

    let table = random_table(7, 11);
    let params = [entries, TABLE_ENTRIES, 0, 0];
    let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("strata.device_costs.params"),
        contents: bytemuck::cast_slice(&params),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let words = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("strata.device_costs.words"),
        contents: bytemuck::cast_slice(&table),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let texels = TABLE_ENTRIES * TEXELS_PER_ENTRY;
    let texture = device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some("strata.device_costs.texels"),
            size: wgpu::Extent3d {
                width: TEXTURE_WIDTH,
                height: texels / TEXTURE_WIDTH,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&table),
    );
    let view = texture.create_view(&Default::default());
    let invocations = u64::from(WORKGROUP * WORKGROUPS);
    let folds_bytes = invocations * 4;
    let folds = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("strata.device_costs.folds"),
        size: folds_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    // The store kernels' outputs: two halves of a vec4 per invocation, as a buffer and as a
    // texture of TEXTURE_WIDTH texels a row.
    let stores_bytes = 2 * invocations * 16;
    let stores = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("strata.device_costs.stores"),
        size: stores_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let stored_texels = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("strata.device_costs.stored_texels"),
        size: wgpu::Extent3d {
            width: TEXTURE_WIDTH,
            height: (2 * invocations / u64::from(TEXTURE_WIDTH)) as u32,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Uint,
        usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let stored_view = stored_texels.create_view(&Default::default());
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("strata.device_costs.staging"),
        size: stores_bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });

    // One layout for every kernel, with all six bindings, whatever each kernel uses.
    let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    };
    let buffer = |ty| wgpu::BindingType::Buffer {
        ty,
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let storage = |read_only| buffer(wgpu::BufferBindingType::Storage { read_only });
    let group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("strata.device_costs"),
        entries: &[
            entry(0, buffer(wgpu::BufferBindingType::Uniform)),
            entry(1, storage(true)),
            entry(2, storage(false)),
            entry(
                3,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Uint,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ),
            entry(4, storage(false)),
            entry(
                5,
                wgpu::BindingType::StorageTexture {
                    access: wgpu::StorageTextureAccess::WriteOnly,
                    format: wgpu::TextureFormat::Rgba32Uint,
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
            ),
        ],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("strata.device_costs"),
        bind_group_layouts: &[Some(&group_layout)],
        immediate_size: 0,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("strata.device_costs"),
        layout: &group_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: words.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: folds.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: stores.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: wgpu::BindingResource::TextureView(&stored_view),
            },
        ],
    });

    let mut timings = Vec::new();
    for kernel in KERNELS.iter().filter(|k| subgroups || !k.subgroups) {
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: Some(&layout),
            module: &module,
            entry_point: Some(kernel.entry),
            compilation_options: Default::default(),
            cache: None,
        });
        let mut best_ms = f64::INFINITY;
        for run in 0..=repeat {
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.dispatch_workgroups(WORKGROUPS, 1, 1);
            }
            let start = Instant::now();
            ctx.queue.submit([encoder.finish()]);
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::Device(format!("device-costs kernel {}: {e}", kernel.entry)))?;
            if run > 0 {
                best_ms = best_ms.min(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        let outputs = Outputs {
            folds: &folds,
            stores: &stores,
            texels: &stored_texels,
            staging: &staging,
        };
        check(&ctx, &outputs, kernel, &table, entries)?;
        timings.push(Timing { kernel, best_ms });
    }
    print_table(&ctx, &timings, entries, repeat, subgroups);
    Ok(())
}

/// Where the kernels write, and the buffer their results are read back through.
struct Outputs<'a> {
    folds: &'a wgpu::Buffer,
    stores: &'a wgpu::Buffer,
    texels: &'a wgpu::Texture,
    staging: &'a wgpu::Buffer,
}

/// Reads `kernel`'s results back and compares every invocation's with the host's.
fn check(
    ctx: &GpuContext,
    outputs: &Outputs,
    kernel: &Kernel,
    table: &[[u32; 4]],
    entries: u32,
) -> Result<()> {
    let got = read_back(ctx, outputs, kernel.output)?;
    let invocations = (WORKGROUP * WORKGROUPS) as usize;
    let mismatch = (0..WORKGROUPS).find_map(|wg| {
        let mut lanes = (wg * WORKGROUP) as usize..((wg + 1) * WORKGROUP) as usize;
        match kernel.output {
            Output::Folds => {
                let want = host_fold(kernel.entry, table, wg, entries);
                lanes
                    .find(|&i| got[i] != want)
                    .map(|i| (i, format!("folded {:#010x}, the host {want:#010x}", got[i])))
            }
            Output::Stores | Output::Texels => {
                let want = host_stores(table, wg, entries);
                lanes.find_map(|i| {
                    (0..2).find_map(|half| {
                        let at = (half * invocations + i) * 4;
                        let stored = &got[at..at + 4];
                        (stored != want[half]).then(|| {
                            (
                                i,
                                format!(
                                    "stored {stored:?} in half {half}, the host {:?}",
                                    want[half]
                                ),
                            )
                        })
                    })
                })
            }
        }
    });
    match mismatch {
        None => Ok(()),
        Some((i, what)) => Err(Error::Device(format!(
            "device-costs kernel {}: invocation {i} {what}: the kernel ran wrongly on this \
             device, so no time is reported",
            kernel.entry
        ))),
    }
}

/// The words a kernel writing to `output` left there, through the staging buffer.
fn read_back(ctx: &GpuContext, outputs: &Outputs, output: Output) -> Result<Vec<u32>> {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    let bytes = match output {
        Output::Folds | Output::Stores => {
            let buffer = match output == Output::Folds {
                true => outputs.folds,
                false => outputs.stores,
            };
            encoder.copy_buffer_to_buffer(buffer, 0, outputs.staging, 0, buffer.size());
            buffer.size()
        }
        Output::Texels => {
            let size = outputs.texels.size();
            encoder.copy_texture_to_buffer(
                outputs.texels.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: outputs.staging,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(TEXTURE_WIDTH * 16),
                        rows_per_image: None,
                    },
                },
                size,
            );
            u64::from(size.width) * u64::from(size.height) * 16
        }
    };
    ctx.queue.submit([encoder.finish()]);
    let slice = outputs.staging.slice(..bytes);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Device(format!("device-costs readback: {e}")))?;
    rx.recv()
        .map_err(|e| Error::Device(format!("device-costs readback lost: {e}")))?
        .map_err(|e| Error::Device(format!("device-costs readback failed: {e}")))?;
    let words = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| Error::Device(format!("device-costs readback mapping failed: {e}")))?;
        bytemuck::pod_collect_to_vec(&view[..])
    };
    outputs.staging.unmap();
    Ok(words)
}

fn print_table(ctx: &GpuContext, timings: &[Timing], entries: u32, repeat: u32, subgroups: bool) {
    println!("machine: {}", crate::bench::machine_description());
    println!(
        "device: {}; {} workgroups of {WORKGROUP}, {entries} entries of {ENTRY_WORDS} words per \
         invocation, best of {repeat} runs after a warm-up; every result checked against the host",
        ctx.info.name, WORKGROUPS
    );
    if !subgroups {
        println!("no subgroup operations on this device: shuffles and branches not measured");
    }
    let passes = f64::from(WORKGROUP * WORKGROUPS) * f64::from(entries);
    let base = timings
        .iter()
        .find(|t| t.kernel.entry == "baseline")
        .map_or(0.0, |t| t.best_ms);
    println!(
        "{:<18} {:<42} {:>10} {:>16}",
        "kernel", "what", "time ms", "ps/word over base"
    );
    for t in timings {
        let extra = (t.best_ms - base) * 1e9 / (passes * t.kernel.words_per_pass() as f64);
        println!(
            "{:<18} {:<42} {:>10.2} {:>16.1}",
            t.kernel.entry, t.kernel.what, t.best_ms, extra
        );
    }
    let time = |entry: &str| timings.iter().find(|t| t.kernel.entry == entry);
    for (construct, taken, skipped) in [
        ("an if", "branch_taken", "branch_skipped"),
        ("a loop", "loop_taken", "loop_skipped"),
    ] {
        if let (Some(taken), Some(skipped)) = (time(taken), time(skipped)) {
            let share = (skipped.best_ms - base) / (taken.best_ms - base).max(1e-9);
            println!(
                "{construct} no lane enters costs {:.0} % of one every lane runs (a GPU: ≈ 0 %)",
                100.0 * share.clamp(0.0, 9.99)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_fold_depends_on_every_word_and_the_order() {
        let table = random_table(1, 2);
        let base = host_fold("lane_loads", &table, 3, 40);
        let mut changed = table.clone();
        let e = entry_index(3, 17);
        changed[(e * TEXELS_PER_ENTRY + 2) as usize][1] ^= 1 << 9;
        assert_ne!(host_fold("lane_loads", &changed, 3, 40), base);
        // Two entries swapped give another fold (the kernels must keep the order).
        let mut swapped = table.clone();
        let (x, y) = (entry_index(3, 5) as usize, entry_index(3, 6) as usize);
        for w in 0..TEXELS_PER_ENTRY as usize {
            swapped.swap(x * 4 + w, y * 4 + w);
        }
        assert_ne!(host_fold("lane_loads", &swapped, 3, 40), base);
        // The branch kernels' folds differ, so a skipped branch is told from a taken one.
        assert_ne!(
            host_fold("branch_taken", &table, 3, 40),
            host_fold("branch_skipped", &table, 3, 40)
        );
    }

    #[test]
    fn the_host_stores_are_the_last_fold_of_each_parity() {
        let table = random_table(3, 4);
        // One pass writes the first half only; its words are the fold plus 0 … 3.
        let one = host_stores(&table, 5, 1);
        assert_eq!(one[1], [0; 4]);
        assert_eq!(
            one[0],
            std::array::from_fn(|i| one[0][0].wrapping_add(i as u32))
        );
        // A third pass overwrites the first half and leaves the second's from pass two.
        let (two, three) = (host_stores(&table, 5, 2), host_stores(&table, 5, 3));
        assert_eq!(two[0], one[0]);
        assert_ne!(two[1], [0; 4]);
        assert_eq!(three[1], two[1]);
        assert_ne!(three[0], two[0]);
        // They follow the baseline's fold, entry words included.
        let mut changed = table.clone();
        changed[(entry_index(5, 0) * TEXELS_PER_ENTRY + 3) as usize][2] ^= 1 << 4;
        assert_ne!(host_stores(&changed, 5, 3), three);
    }
}
