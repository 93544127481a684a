//! Host-side specialisation of the raster module: the WGSL `override`s of a variant are
//! resolved by naga, the `if`s they decide are replaced by the branch taken, and what is left
//! unreachable is dropped before the driver sees the module.
//!
//! Why: naga's SPIR-V writer emits both sides of an `if` whose condition is a constant, and
//! lavapipe (Mesa 22.3) translates and optimises the dead side before it folds it, so a
//! static in-focus variant paid for the motion, defocus, texture and transparency code it
//! never runs (measured: four fifths of its pipeline creation, 373–425 ms → 67–80 ms). The images do not
//! change — the same operations run on the same values — which the specialised-vs-
//! `--force-effects` and GPU-vs-oracle tests check.

use naga::back::PipelineConstants;
use naga::back::pipeline_constants::process_overrides;
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use naga::{Arena, Block, Expression, Handle, Literal, Module, ShaderStage, Statement};

/// A module parsed and validated once, from which variants are specialised.
pub struct GenericModule {
    pub module: Module,
    pub info: ModuleInfo,
}

impl GenericModule {
    /// Parses and validates WGSL source; an error names the stage (`label`) and naga's message.
    pub fn parse(label: &str, source: &str) -> Result<Self, String> {
        let module = naga::front::wgsl::parse_str(source)
            .map_err(|e| format!("{label}: {}", e.emit_to_string(source)))?;
        let info = validator()
            .validate(&module)
            .map_err(|e| format!("{label}: {}", e.emit_to_string(source)))?;
        Ok(Self { module, info })
    }

    /// The module of `entry` alone with `constants` applied and the code they rule out
    /// removed: no overrides left, so the pipeline needs no constants.
    pub fn specialise(&self, entry: &str, constants: &[(&str, f64)]) -> Result<Module, String> {
        let constants: PipelineConstants = constants
            .iter()
            .map(|&(name, value)| (name.to_string(), value))
            .collect();
        let (module, _) = process_overrides(
            &self.module,
            &self.info,
            Some((ShaderStage::Compute, entry)),
            &constants,
        )
        .map_err(|e| format!("{entry}: overrides: {e}"))?;
        let mut module = module.into_owned();
        let Module {
            constants,
            global_expressions,
            functions,
            entry_points,
            ..
        } = &mut module;
        let decided = |expressions: &Arena<Expression>, c| match expressions[c] {
            Expression::Constant(c) => constant_bool(&global_expressions[constants[c].init]),
            ref e => constant_bool(e),
        };
        let bodies = functions
            .iter_mut()
            .map(|(_, f)| f)
            .chain(entry_points.iter_mut().map(|e| &mut e.function));
        for function in bodies {
            // naga lowers `a && b` to `if a { t = b; } else { t = false; }` on a fresh local
            // `t`: once `a` is decided false, `t` is too, which decides the `if` on it, and
            // so on along a chain of `&&`.
            loop {
                let falses = false_locals(function);
                let expressions = &function.expressions;
                let decide = |c| decide(expressions, c, &falses, &decided);
                if !prune(&mut function.body, &decide) {
                    break;
                }
            }
            // Names of expressions keep them alive through compaction; the removed branches
            // named some, so names go (they only label the SPIR-V for debuggers).
            function.named_expressions.clear();
        }
        naga::compact::compact(&mut module, naga::compact::KeepUnused::No);
        validator()
            .validate(&module)
            .map_err(|e| format!("{entry}: specialised module does not validate: {e}"))?;
        Ok(module)
    }
}

fn constant_bool(e: &Expression) -> Option<bool> {
    match *e {
        Expression::Literal(Literal::Bool(b)) => Some(b),
        _ => None,
    }
}

/// What a condition is known to be: a constant (`decided`), the negation of a known value,
/// or a load of a local in `falses`.
fn decide(
    expressions: &Arena<Expression>,
    condition: Handle<Expression>,
    falses: &[Handle<naga::LocalVariable>],
    decided: &impl Fn(&Arena<Expression>, Handle<Expression>) -> Option<bool>,
) -> Option<bool> {
    match expressions[condition] {
        Expression::Unary {
            op: naga::UnaryOperator::LogicalNot,
            expr,
        } => decide(expressions, expr, falses, decided).map(|b| !b),
        Expression::Load { pointer } => match expressions[pointer] {
            Expression::LocalVariable(local) => falses.contains(&local).then_some(false),
            _ => None,
        },
        _ => decided(expressions, condition),
    }
}

/// The `bool` locals of `function` that are false wherever they are read: zero-initialised
/// (no initialiser) or initialised false, only ever stored the literal false, and never
/// passed to a function (the only other way a pointer to a scalar local can be used).
fn false_locals(function: &naga::Function) -> Vec<Handle<naga::LocalVariable>> {
    let expressions = &function.expressions;
    let local_of = |pointer: Handle<Expression>| match expressions[pointer] {
        Expression::LocalVariable(local) => Some(local),
        _ => None,
    };
    let mut candidates: Vec<_> = function
        .local_variables
        .iter()
        .filter(|(_, v)| {
            v.init
                .is_none_or(|i| constant_bool(&expressions[i]) == Some(false))
        })
        .map(|(handle, _)| handle)
        .collect();
    visit(&function.body, &mut |statement| match *statement {
        Statement::Store { pointer, value } => {
            if let Some(local) = local_of(pointer)
                && constant_bool(&expressions[value]) != Some(false)
            {
                candidates.retain(|&c| c != local);
            }
        }
        Statement::Call { ref arguments, .. } => {
            for &argument in arguments {
                if let Some(local) = local_of(argument) {
                    candidates.retain(|&c| c != local);
                }
            }
        }
        _ => {}
    });
    candidates
}

/// Calls `f` on every statement of `block` and of the blocks it nests.
fn visit(block: &Block, f: &mut impl FnMut(&Statement)) {
    for statement in block.iter() {
        f(statement);
        match statement {
            Statement::If { accept, reject, .. } => {
                visit(accept, f);
                visit(reject, f);
            }
            Statement::Block(inner) => visit(inner, f),
            Statement::Loop {
                body, continuing, ..
            } => {
                visit(body, f);
                visit(continuing, f);
            }
            Statement::Switch { cases, .. } => cases.iter().for_each(|c| visit(&c.body, f)),
            _ => {}
        }
    }
}

// Subgroup operations pass here; the device refuses a module that uses what it lacks, and
// the raster uses them only where the device has them (shaders.rs `raster`).
fn validator() -> Validator {
    Validator::new(
        ValidationFlags::all(),
        Capabilities::default() | Capabilities::SUBGROUP,
    )
}

/// Replaces every `if` whose condition `decided` knows by a block of the branch taken, in
/// `block` and the blocks it nests; returns whether it replaced any.
fn prune(block: &mut Block, decided: &impl Fn(Handle<Expression>) -> Option<bool>) -> bool {
    let mut changed = false;
    for (statement, _) in block.span_iter_mut() {
        match statement {
            Statement::If {
                condition,
                accept,
                reject,
            } => match decided(*condition) {
                Some(taken) => {
                    let mut kept = std::mem::take(if taken { accept } else { reject });
                    prune(&mut kept, decided);
                    *statement = Statement::Block(kept);
                    changed = true;
                }
                None => changed |= prune(accept, decided) | prune(reject, decided),
            },
            Statement::Block(inner) => changed |= prune(inner, decided),
            Statement::Loop {
                body, continuing, ..
            } => changed |= prune(body, decided) | prune(continuing, decided),
            Statement::Switch { cases, .. } => {
                for case in cases {
                    changed |= prune(&mut case.body, decided);
                }
            }
            _ => {}
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOURCE: &str = "
        override A: bool = true;
        override B: u32 = 1u;
        @group(0) @binding(0) var<storage, read_write> out: array<u32>;
        @group(0) @binding(1) var<storage, read> dead_only: array<u32>;
        fn dead() -> u32 { return dead_only[0]; }
        @compute @workgroup_size(1) fn main() {
            if A && out[1] > 0u && out[2] > 0u { out[0] = dead(); }
            if B == 2u { out[2] = 1u; } else { out[3] = 3u; }
            var seen = false;
            for (var i = 0u; i < 4u; i++) { if out[i] == 7u { seen = true; } }
            if seen { out[4] = 1u; }
        }";

    fn ifs(block: &Block) -> usize {
        let mut n = 0;
        visit(block, &mut |s| {
            n += matches!(s, Statement::If { .. }) as usize
        });
        n
    }

    fn specialised(a: bool, b: u32) -> Module {
        let generic = GenericModule::parse("test", SOURCE).expect("parses");
        generic
            .specialise("main", &[("A", a as u32 as f64), ("B", b as f64)])
            .expect("specialises")
    }

    /// A decided `&&` chain goes with the function and the binding only it used; an `if`
    /// on a runtime value, and a local a runtime `if` sets, stay.
    #[test]
    fn decided_ifs_go_with_what_only_they_used() {
        let off = specialised(false, 1);
        assert!(
            off.overrides.is_empty(),
            "overrides left: {:?}",
            off.overrides
        );
        assert_eq!(off.functions.len(), 0, "`dead` is unreachable");
        assert_eq!(off.global_variables.len(), 1, "only `out` stays bound");
        let main = &off.entry_points[0].function;
        // Left: the loop's exit test, its `if out[i] == 7u` and `if seen`.
        assert_eq!(ifs(&main.body), 3);

        let on = specialised(true, 2);
        assert_eq!(on.functions.len(), 1);
        assert_eq!(on.global_variables.len(), 2);
        // `A` decided, the chain keeps the `if` that short-circuits its second test and the
        // `if` on its result; `B == 2u` goes.
        assert_eq!(ifs(&on.entry_points[0].function.body), 3 + 2);
    }

    /// Every raster entry point specialises and validates at both ends of the variant space,
    /// and the effects that touch an entry point's code make it smaller when off.
    #[test]
    fn raster_entry_points_specialise() {
        let source = super::super::shaders::stage_source(super::super::shaders::RASTER_SUBGROUPS);
        let generic = GenericModule::parse("raster.wgsl", &source).expect("parses");
        let flags = [
            "MOTION",
            "DEFOCUS",
            "TRANSPARENCY",
            "TEXTURES",
            "PERMUTE_AXES",
        ];
        let size = |entry, on| {
            let constants: Vec<_> = flags.iter().map(|&f| (f, on)).collect();
            let module = generic.specialise(entry, &constants).expect("specialises");
            let functions = module.functions.iter().map(|(_, f)| f.expressions.len());
            functions.sum::<usize>() + module.entry_points[0].function.expressions.len()
        };
        for entry in ["raster", "raster_cells", "shade_samples"] {
            let (off, on) = (size(entry, 0.0), size(entry, 1.0));
            assert!(
                off * 4 < on * 3,
                "{entry}: {off} expressions with effects off, {on} on"
            );
        }
        assert_eq!(size("order_samples", 0.0), size("order_samples", 1.0));
    }
}
