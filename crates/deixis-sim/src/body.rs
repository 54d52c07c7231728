//! A rigged human body for the pixel-level simulator: the CC0 MakeHuman base
//! mesh (`../shared/data/human`), its default skeleton and skin weights,
//! body-shape morph targets, and outfits, shoes and hair fitted to the body
//! by their `.mhclo` files. A [`Body`] is one person's rest mesh (shape mixed
//! from the targets, scaled to a stature, in the body frame of
//! [`crate::human`]: x right, y forward, z up, metres, feet on z = 0); it is
//! posed by forward kinematics of the arm chains and linear blend skinning
//! ([`Body::pose`]), which also gives the rig's BODY_25 joints, the ground
//! truth of the pose stage.
//!
//! MakeHuman's own frame is x = the body's left, y up, z forward, in
//! decimetres; [`Body::new`] converts once.

use crate::geom::{add, cross, dot, mul, sub, unit, V3};
use deixis_core::skeleton::{joint, JOINTS};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A failure to read the body's files, naming the file and line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BodyError(pub String);

fn err(path: &Path, line: usize, what: impl std::fmt::Display) -> BodyError {
    BodyError(format!("{} line {line}: {what}", path.display()))
}

fn read(path: &Path) -> Result<String, BodyError> {
    std::fs::read_to_string(path).map_err(|e| BodyError(format!("cannot read {}: {e}", path.display())))
}

/// The default location of the body's files: `$DEIXIS_HUMAN`, else
/// `../shared/data/human` from the workspace root.
pub fn default_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("DEIXIS_HUMAN") {
        return PathBuf::from(d);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/human")
}

/// What a triangle is made of (its colour comes from the person's look).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Material {
    /// Skin.
    Skin = 0,
    /// The outfit's upper part (above the hips).
    Top = 1,
    /// The outfit's lower part.
    Bottom = 2,
    /// Shoes.
    Shoes = 3,
    /// Hair.
    Hair = 4,
}

/// An asset fitted to the body (`.mhclo`): each vertex a weighted sum of
/// three body vertices plus an offset scaled by the body's size.
#[derive(Debug, Clone)]
pub struct Proxy {
    /// Name (the file's stem).
    pub name: String,
    refs: Vec<([u32; 3], [f64; 3], V3)>,
    scales: [(u32, u32, f64); 3],
    faces: Vec<Vec<u32>>,
    delete: Vec<u32>,
}

#[derive(Debug, Clone)]
struct Bone {
    name: String,
    parent: Option<usize>,
    head: Vec<u32>,
}

/// Everything read from the body's folder, shared by every simulated person.
#[derive(Debug, Clone)]
pub struct BodyAssets {
    verts: Vec<V3>,
    faces: Vec<[u32; 4]>,
    bones: Vec<Bone>,
    /// Per vertex: (bone, weight), weights summing to one.
    weights: Vec<Vec<(u16, f64)>>,
    /// Morph targets by name: sparse vertex offsets.
    targets: Vec<(String, Vec<(u32, V3)>)>,
    /// Outfits (body clothes), shoes and hair.
    pub outfits: Vec<Proxy>,
    /// Shoes.
    pub shoes: Vec<Proxy>,
    /// Hair styles.
    pub hair: Vec<Proxy>,
}

fn parse_obj(path: &Path, group: Option<&str>) -> Result<(Vec<V3>, Vec<Vec<u32>>), BodyError> {
    let text = read(path)?;
    let (mut v, mut f) = (Vec::new(), Vec::new());
    let mut in_group = group.is_none();
    for (i, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut p = [0.0; 3];
                for c in &mut p {
                    *c = it
                        .next()
                        .and_then(|s| s.parse::<f64>().ok())
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| err(path, i + 1, "a vertex needs three finite numbers"))?;
                }
                v.push(p);
            }
            Some("g") => in_group = group.is_none_or(|g| it.next() == Some(g)),
            Some("f") if in_group => {
                let mut face = Vec::with_capacity(4);
                for s in it {
                    let k: u32 = s
                        .split('/')
                        .next()
                        .and_then(|x| x.parse().ok())
                        .filter(|&k: &u32| k >= 1)
                        .ok_or_else(|| err(path, i + 1, format!("bad face index `{s}`")))?;
                    face.push(k - 1);
                }
                if face.len() < 3 {
                    return Err(err(path, i + 1, "a face needs three vertices"));
                }
                f.push(face);
            }
            _ => {}
        }
    }
    let n = v.len() as u32;
    if f.iter().flatten().any(|&k| k >= n) {
        return Err(BodyError(format!(
            "{}: a face names a vertex beyond the {n} there are",
            path.display()
        )));
    }
    Ok((v, f))
}

fn parse_target(path: &Path, n: usize) -> Result<Vec<(u32, V3)>, BodyError> {
    let text = read(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let x: Vec<&str> = line.split_whitespace().collect();
        let k = x
            .first()
            .and_then(|s| s.parse::<u32>().ok())
            .filter(|&k| (k as usize) < n);
        let d: Option<Vec<f64>> = x.get(1..4).map(|s| s.iter().filter_map(|t| t.parse().ok()).collect());
        match (k, d) {
            (Some(k), Some(d)) if d.len() == 3 && d.iter().all(|v| v.is_finite()) => out.push((k, [d[0], d[1], d[2]])),
            _ => return Err(err(path, i + 1, "expected `vertex dx dy dz`")),
        }
    }
    Ok(out)
}

fn parse_proxy(dir: &Path, n: usize) -> Result<Proxy, BodyError> {
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let path = dir.join(format!("{name}.mhclo"));
    let text = read(&path)?;
    let mut refs = Vec::new();
    let mut scales = [(0, 0, 1.0); 3];
    let mut delete = Vec::new();
    let mut obj = None;
    #[derive(PartialEq)]
    enum Sec {
        Head,
        Verts,
        Delete,
    }
    let mut sec = Sec::Head;
    let vert = |s: &str, i: usize| -> Result<u32, BodyError> {
        s.parse::<u32>()
            .ok()
            .filter(|&k| (k as usize) < n)
            .ok_or_else(|| err(&path, i + 1, format!("`{s}` is not a body vertex")))
    };
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let x: Vec<&str> = t.split_whitespace().collect();
        match x[0] {
            "verts" => {
                sec = Sec::Verts;
                continue;
            }
            "delete_verts" => {
                sec = Sec::Delete;
                continue;
            }
            "obj_file" if x.len() > 1 => obj = Some(x[1].to_string()),
            "x_scale" | "y_scale" | "z_scale" if x.len() == 4 => {
                let a = usize::from(x[0].as_bytes()[0] - b'x');
                let den: f64 = x[3]
                    .parse()
                    .ok()
                    .filter(|d: &f64| d.is_finite() && *d > 0.0)
                    .ok_or_else(|| err(&path, i + 1, "a scale needs a positive length"))?;
                scales[a] = (vert(x[1], i)?, vert(x[2], i)?, den);
            }
            _ => {}
        }
        if x[0].parse::<f64>().is_err() {
            continue;
        }
        match sec {
            Sec::Verts => {
                let num: Vec<f64> = x.iter().filter_map(|s| s.parse().ok()).collect();
                if num.len() == 9 && num.iter().all(|v| v.is_finite()) {
                    refs.push((
                        [vert(x[0], i)?, vert(x[1], i)?, vert(x[2], i)?],
                        [num[3], num[4], num[5]],
                        [num[6], num[7], num[8]],
                    ));
                } else if num.len() == 1 {
                    let k = vert(x[0], i)?;
                    refs.push(([k, k, k], [1.0, 0.0, 0.0], [0.0; 3]));
                } else {
                    return Err(err(&path, i + 1, "expected `v1 v2 v3 w1 w2 w3 d1 d2 d3`"));
                }
            }
            Sec::Delete => {
                let mut k = 0;
                while k < x.len() {
                    let a = vert(x[k], i)?;
                    if x.get(k + 1) == Some(&"-") {
                        let b = vert(x.get(k + 2).copied().unwrap_or(""), i)?;
                        delete.extend(a..=b);
                        k += 3;
                    } else {
                        delete.push(a);
                        k += 1;
                    }
                }
            }
            Sec::Head => {}
        }
    }
    let obj = obj.ok_or_else(|| BodyError(format!("{} names no obj_file", path.display())))?;
    let (v, faces) = parse_obj(&dir.join(obj), None)
        .map_err(|e| BodyError(format!("{} (the obj_file of {})", e.0, path.display())))?;
    if v.len() != refs.len() {
        return Err(BodyError(format!(
            "{}: {} fitted vertices for the {} of its mesh",
            path.display(),
            refs.len(),
            v.len()
        )));
    }
    Ok(Proxy {
        name,
        refs,
        scales,
        faces,
        delete,
    })
}

fn proxies(dir: &Path, n: usize, filter: impl Fn(&str) -> bool) -> Result<Vec<Proxy>, BodyError> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| BodyError(format!("cannot list {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && p.file_name().is_some_and(|s| filter(&s.to_string_lossy())))
        .collect();
    dirs.sort();
    dirs.iter().map(|d| parse_proxy(d, n)).collect()
}

/// The six young-adult body types of `targets/macrodetails`, in the order of
/// [`Look::build`].
pub const BUILDS: [&str; 6] = [
    "african-female-young",
    "african-male-young",
    "asian-female-young",
    "asian-male-young",
    "caucasian-female-young",
    "caucasian-male-young",
];

impl BodyAssets {
    /// Reads the mesh, skeleton, weights, targets and assets of `dir`.
    pub fn load(dir: &Path) -> Result<BodyAssets, BodyError> {
        let mh = dir.join("makehuman");
        let (verts, faces) = parse_obj(&mh.join("3dobjs/base.obj"), Some("body"))?;
        let faces: Vec<[u32; 4]> = faces
            .into_iter()
            .map(|f| [f[0], f[1], f[2], *f.get(3).unwrap_or(&f[2])])
            .collect();
        let n = verts.len();
        let skel_path = mh.join("rigs/default.mhskel");
        let skel: serde_json::Value =
            serde_json::from_str(&read(&skel_path)?).map_err(|e| BodyError(format!("{}: {e}", skel_path.display())))?;
        let bad = |what: &str| BodyError(format!("{}: {what}", skel_path.display()));
        let bones_j = skel["bones"].as_object().ok_or_else(|| bad("no `bones`"))?;
        let joints_j = skel["joints"].as_object().ok_or_else(|| bad("no `joints`"))?;
        let mut names: Vec<&String> = bones_j.keys().collect();
        names.sort();
        let index: HashMap<&str, usize> = names.iter().enumerate().map(|(i, s)| (s.as_str(), i)).collect();
        let mut bones = Vec::with_capacity(names.len());
        for name in &names {
            let b = &bones_j[name.as_str()];
            let head = b["head"].as_str().ok_or_else(|| bad("a bone without `head`"))?;
            let head: Vec<u32> = joints_j
                .get(head)
                .and_then(|v| v.as_array())
                .ok_or_else(|| bad(&format!("joint `{head}` missing")))?
                .iter()
                .filter_map(|v| v.as_u64().map(|k| k as u32))
                .filter(|&k| (k as usize) < n)
                .collect();
            if head.is_empty() {
                return Err(bad(&format!("joint of `{name}` names no vertex")));
            }
            let parent = match b["parent"].as_str() {
                Some(p) => Some(*index.get(p).ok_or_else(|| bad(&format!("unknown parent `{p}`")))?),
                None => None,
            };
            bones.push(Bone {
                name: (*name).clone(),
                parent,
                head,
            });
        }
        for (i, b) in bones.iter().enumerate() {
            let (mut p, mut steps) = (Some(i), 0);
            while let Some(k) = p {
                p = bones[k].parent;
                steps += 1;
                if steps > bones.len() {
                    return Err(bad(&format!("the parents of `{}` form a cycle", b.name)));
                }
            }
        }
        let w_path = mh.join("rigs/default_weights.mhw");
        let wj: serde_json::Value =
            serde_json::from_str(&read(&w_path)?).map_err(|e| BodyError(format!("{}: {e}", w_path.display())))?;
        let mut weights: Vec<Vec<(u16, f64)>> = vec![Vec::new(); n];
        for (bone, list) in wj["weights"]
            .as_object()
            .ok_or_else(|| BodyError(format!("{}: no `weights`", w_path.display())))?
        {
            let Some(&b) = index.get(bone.as_str()) else {
                continue;
            };
            for pair in list.as_array().into_iter().flatten() {
                if let (Some(v), Some(w)) = (pair[0].as_u64(), pair[1].as_f64()) {
                    if (v as usize) < n && w.is_finite() && w > 0.0 {
                        weights[v as usize].push((b as u16, w));
                    }
                }
            }
        }
        let root = index.get("root").copied().unwrap_or(0) as u16;
        for w in &mut weights {
            let s: f64 = w.iter().map(|p| p.1).sum();
            if s > 0.0 {
                w.iter_mut().for_each(|p| p.1 /= s);
            } else {
                w.push((root, 1.0));
            }
        }
        let tdir = mh.join("targets/macrodetails");
        let mut targets = Vec::new();
        for b in BUILDS {
            targets.push((b.to_string(), parse_target(&tdir.join(format!("{b}.target")), n)?));
        }
        for h in [
            "female-young-averagemuscle-averageweight-maxheight",
            "male-young-averagemuscle-averageweight-maxheight",
        ] {
            targets.push((
                h.to_string(),
                parse_target(&tdir.join(format!("height/{h}.target")), n)?,
            ));
        }
        let clothes = dir.join("assets/clothes");
        Ok(BodyAssets {
            outfits: proxies(&clothes, n, |s| !s.starts_with("shoes"))?,
            shoes: proxies(&clothes, n, |s| s.starts_with("shoes"))?,
            hair: proxies(&dir.join("assets/hair"), n, |_| true)?,
            verts,
            faces,
            bones,
            weights,
            targets,
        })
    }

    fn bone(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }
}

/// How one simulated person looks.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Mix of the body types of [`BUILDS`] (weights, summing to one).
    pub build: [f64; 6],
    /// Towards the tall build's proportions (0 … 1).
    pub tall: f64,
    /// Index into [`BodyAssets::outfits`].
    pub outfit: usize,
    /// Index into [`BodyAssets::shoes`].
    pub shoes: usize,
    /// Index into [`BodyAssets::hair`], or none.
    pub hair: Option<usize>,
    /// Linear RGB (0–1) of skin, top, bottom, shoes, hair.
    pub colours: [V3; 5],
}

impl Look {
    /// A look drawn from `seed`: build, outfit, hair and colours.
    pub fn seeded(assets: &BodyAssets, seed: u64) -> Look {
        let mut s = seed;
        let mut next = move || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let female = next() < 0.5;
        let region = (next() * 3.0) as usize % 3;
        let mut build = [0.0; 6];
        build[region * 2 + usize::from(!female)] = 0.7;
        build[((region + 1) % 3) * 2 + usize::from(!female)] = 0.3;
        let pick = |n: usize, u: f64| {
            if n == 0 {
                0
            } else {
                ((u * n as f64) as usize).min(n - 1)
            }
        };
        const SKIN: [V3; 4] = [
            [0.80, 0.62, 0.52],
            [0.62, 0.44, 0.33],
            [0.42, 0.28, 0.20],
            [0.88, 0.72, 0.62],
        ];
        const CLOTH: [V3; 8] = [
            [0.10, 0.12, 0.25],
            [0.55, 0.08, 0.07],
            [0.12, 0.30, 0.14],
            [0.70, 0.55, 0.20],
            [0.15, 0.15, 0.15],
            [0.75, 0.75, 0.72],
            [0.20, 0.35, 0.60],
            [0.85, 0.40, 0.05],
        ];
        const HAIR: [V3; 4] = [
            [0.05, 0.04, 0.03],
            [0.25, 0.15, 0.08],
            [0.55, 0.40, 0.20],
            [0.35, 0.33, 0.30],
        ];
        let top = CLOTH[pick(CLOTH.len(), next())];
        let bottom = CLOTH[pick(CLOTH.len(), next())];
        Look {
            build,
            tall: next(),
            outfit: pick(assets.outfits.len(), next()),
            shoes: pick(assets.shoes.len(), next()),
            hair: (!assets.hair.is_empty()).then(|| pick(assets.hair.len(), next())),
            colours: [
                SKIN[pick(4, next())],
                top,
                bottom,
                [0.08, 0.07, 0.07],
                HAIR[pick(4, next())],
            ],
        }
    }
}

/// Both arms' directions, body frame (unit vectors): shoulder → elbow and
/// elbow → wrist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmsPose {
    /// Right arm (upper, fore).
    pub right: (V3, V3),
    /// Left arm (upper, fore).
    pub left: (V3, V3),
}

/// One person's rest mesh, ready to pose.
#[derive(Debug, Clone)]
pub struct Body {
    /// Rest vertices, body frame, m (body first, then fitted assets).
    rest: Vec<V3>,
    /// Skinning per vertex.
    weights: Vec<Vec<(u16, f64)>>,
    /// Triangles and their material.
    pub tris: Vec<([u32; 3], Material)>,
    /// Rest bone heads, body frame.
    heads: Vec<V3>,
    parents: Vec<Option<usize>>,
    /// Bones: [upper arm, forearm] × [right, left]; and the joint bones.
    arm: [[usize; 2]; 2],
    wrist: [usize; 2],
    hip: [usize; 2],
    knee: [usize; 2],
    ankle: [usize; 2],
    eye: [usize; 2],
    toe: [[usize; 2]; 2],
    /// Vertices for the nose and ears (right, left).
    nose: u32,
    ears: [u32; 2],
    /// Stature, m.
    pub height_m: f64,
    /// The look's colours.
    pub colours: [V3; 5],
}

/// A posed body in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Posed {
    /// Vertices, world frame, m.
    pub verts: Vec<V3>,
    /// The rig's BODY_25 joints, world frame; the small toes and heels are
    /// placed from the foot.
    pub joints: [V3; JOINTS],
}

fn rotation_between(a: V3, b: V3) -> [[f64; 3]; 3] {
    let (a, b) = (unit(a), unit(b));
    let v = cross(a, b);
    let c = dot(a, b);
    if c < -0.999_999 {
        // Half a turn about any axis normal to a.
        let t = if a[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let k = unit(cross(a, t));
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = 2.0 * k[i] * k[j] - if i == j { 1.0 } else { 0.0 };
            }
        }
        return r;
    }
    let k = 1.0 / (1.0 + c);
    [
        [c + v[0] * v[0] * k, v[0] * v[1] * k - v[2], v[0] * v[2] * k + v[1]],
        [v[1] * v[0] * k + v[2], c + v[1] * v[1] * k, v[1] * v[2] * k - v[0]],
        [v[2] * v[0] * k - v[1], v[2] * v[1] * k + v[0], c + v[2] * v[2] * k],
    ]
}

fn apply(r: &[[f64; 3]; 3], p: V3) -> V3 {
    [dot(r[0], p), dot(r[1], p), dot(r[2], p)]
}

fn matmul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    o
}

// BODY_25 indices without a name in `deixis_core::skeleton::joint`.
const B25_R_KNEE: usize = 10;
const B25_R_ANKLE: usize = 11;
const B25_L_KNEE: usize = 13;
const B25_L_ANKLE: usize = 14;
const B25_R_EAR: usize = 17;
const B25_L_EAR: usize = 18;
const B25_L_BIG_TOE: usize = 19;
const B25_L_SMALL_TOE: usize = 20;
const B25_L_HEEL: usize = 21;
const B25_R_BIG_TOE: usize = 22;
const B25_R_SMALL_TOE: usize = 23;
const B25_R_HEEL: usize = 24;

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Body {
    /// One person: the assets shaped by `look` and scaled to `height_m`.
    pub fn new(assets: &BodyAssets, look: &Look, height_m: f64) -> Result<Body, BodyError> {
        if !(height_m.is_finite() && (0.5..=2.5).contains(&height_m)) {
            return Err(BodyError(format!("a stature of {height_m} m is not a person's")));
        }
        // Shape: the base plus the mixed targets (MakeHuman's frame, dm).
        let mut mh = assets.verts.clone();
        let female: f64 = look.build.iter().step_by(2).sum();
        let mut mix: Vec<f64> = look.build.to_vec();
        mix.push(look.tall.clamp(0.0, 1.0) * 0.4 * female);
        mix.push(look.tall.clamp(0.0, 1.0) * 0.4 * (1.0 - female));
        for ((_, t), &w) in assets.targets.iter().zip(&mix) {
            if w == 0.0 {
                continue;
            }
            for &(k, d) in t {
                let p = &mut mh[k as usize];
                *p = add(*p, mul(d, w));
            }
        }
        let centroid = |idx: &[u32], v: &[V3]| -> V3 {
            let s = idx.iter().fold([0.0; 3], |a, &k| add(a, v[k as usize]));
            mul(s, 1.0 / idx.len() as f64)
        };
        // Fitted assets, in the shaped body's frame.
        let outfit = assets.outfits.get(look.outfit);
        let shoes = assets.shoes.get(look.shoes);
        let hair = look.hair.and_then(|h| assets.hair.get(h));
        let mut hidden = vec![false; mh.len()];
        for p in [outfit, shoes].into_iter().flatten() {
            for &k in &p.delete {
                hidden[k as usize] = true;
            }
        }
        let mut verts = mh.clone();
        let mut weights = assets.weights.clone();
        let mut tris = Vec::new();
        let bones = &assets.bones;
        let heads_mh: Vec<V3> = bones.iter().map(|b| centroid(&b.head, &mh)).collect();
        let hip_y = heads_mh[assets.bone("pelvis.L").unwrap_or(0)][1];
        for f in &assets.faces {
            if f.iter().any(|&k| hidden[k as usize]) {
                continue;
            }
            tris.push(([f[0], f[1], f[2]], Material::Skin));
            if f[3] != f[2] {
                tris.push(([f[0], f[2], f[3]], Material::Skin));
            }
        }
        for (p, mat) in [
            (outfit, None),
            (shoes, Some(Material::Shoes)),
            (hair, Some(Material::Hair)),
        ] {
            let Some(p) = p else { continue };
            let base = verts.len() as u32;
            let scale: Vec<f64> = (0..3)
                .map(|a| {
                    let (i, j, den) = p.scales[a];
                    (mh[i as usize][a] - mh[j as usize][a]).abs() / den
                })
                .collect();
            for (r, w, off) in &p.refs {
                let mut q = [off[0] * scale[0], off[1] * scale[1], off[2] * scale[2]];
                let mut sw: HashMap<u16, f64> = HashMap::new();
                for k in 0..3 {
                    q = add(q, mul(mh[r[k] as usize], w[k]));
                    for &(b, bw) in &assets.weights[r[k] as usize] {
                        *sw.entry(b).or_default() += bw * w[k];
                    }
                }
                verts.push(q);
                let mut list: Vec<(u16, f64)> = sw.into_iter().filter(|p| p.1 > 1e-6).collect();
                list.sort_by_key(|p| p.0);
                let s: f64 = list.iter().map(|p| p.1).sum();
                list.iter_mut().for_each(|p| p.1 /= s.max(1e-12));
                weights.push(list);
            }
            for f in &p.faces {
                let m = mat.unwrap_or_else(|| {
                    let y = f.iter().map(|&k| verts[(base + k) as usize][1]).sum::<f64>() / f.len() as f64;
                    if y > hip_y {
                        Material::Top
                    } else {
                        Material::Bottom
                    }
                });
                for k in 1..f.len() - 1 {
                    tris.push(([base + f[0], base + f[k], base + f[k + 1]], m));
                }
            }
        }
        // To the body frame: x right = −x, y forward = z, z up = y; feet on
        // the ground; scaled to the stature (top of the head to the soles).
        let (lo, hi) = mh.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[1]), hi.max(p[1]))
        });
        let s = height_m / (hi - lo);
        let conv = |p: V3| [-p[0] * s, p[2] * s, (p[1] - lo) * s];
        let rest: Vec<V3> = verts.iter().map(|&p| conv(p)).collect();
        let heads: Vec<V3> = heads_mh.iter().map(|&p| conv(p)).collect();
        let b = |name: &str| {
            assets
                .bone(name)
                .ok_or_else(|| BodyError(format!("the skeleton has no bone `{name}`")))
        };
        let lr =
            |stem: &str| -> Result<[usize; 2], BodyError> { Ok([b(&format!("{stem}.R"))?, b(&format!("{stem}.L"))?]) };
        // The shoulder joint is the upper arm bone's head (the humeral head);
        // the arm turns about it.
        let (ua, la) = (lr("upperarm01")?, lr("lowerarm01")?);
        // Nose: the most forward body vertex between the eyes' height and
        // 6 cm below; ears: the outermost head vertices at the eyes' height.
        let eye = lr("eye")?;
        let eye_z = 0.5 * (heads[eye[0]][2] + heads[eye[1]][2]);
        let n_body = assets.verts.len();
        let neck_z = heads[b("neck01")?][2];
        let head_verts: Vec<usize> = (0..n_body)
            .filter(|&k| (rest[k][2] - eye_z).abs() < 0.04 * height_m && rest[k][2] > neck_z)
            .collect();
        let best = |f: &dyn Fn(&V3) -> f64| -> u32 {
            head_verts
                .iter()
                .copied()
                .max_by(|&a, &c| f(&rest[a]).total_cmp(&f(&rest[c])))
                .unwrap_or(0) as u32
        };
        let nose = best(&|p: &V3| {
            if p[2] < eye_z && p[2] > eye_z - 0.035 * height_m {
                p[1]
            } else {
                -1e9
            }
        });
        let ears = [best(&|p: &V3| p[0]), best(&|p: &V3| -p[0])];
        Ok(Body {
            rest,
            weights,
            tris,
            parents: bones.iter().map(|b| b.parent).collect(),
            heads,
            arm: [[ua[0], la[0]], [ua[1], la[1]]],
            wrist: lr("wrist")?,
            hip: lr("upperleg01")?,
            knee: lr("lowerleg01")?,
            ankle: lr("foot")?,
            eye,
            toe: [lr("toe1-1")?, lr("toe5-1")?],
            nose,
            ears,
            height_m,
            colours: look.colours,
        })
    }

    /// The rest (arms-down A-pose) arm directions, body frame.
    pub fn rest_arms(&self) -> ArmsPose {
        let d = |s: usize| {
            let [u, l] = self.arm[s];
            (
                unit(sub(self.heads[l], self.heads[u])),
                unit(sub(self.heads[self.wrist[s]], self.heads[l])),
            )
        };
        ArmsPose {
            right: d(0),
            left: d(1),
        }
    }

    /// Rest shoulder positions (right, left), body frame.
    pub fn shoulders(&self) -> [V3; 2] {
        [self.heads[self.arm[0][0]], self.heads[self.arm[1][0]]]
    }

    /// Poses the body: the arms along `arms`, placed in the world at
    /// `position_m` (ground x, y) turned by `heading_rad` (as
    /// [`crate::human::Human`]).
    pub fn pose(&self, arms: &ArmsPose, position_m: [f64; 2], heading_rad: f64) -> Posed {
        let nb = self.heads.len();
        let rest = self.rest_arms();
        // Global rotation per bone (about its rest head): the arm bones'
        // own, inherited by their children.
        let mut own: Vec<Option<[[f64; 3]; 3]>> = vec![None; nb];
        for (s, (want, have)) in [(arms.right, rest.right), (arms.left, rest.left)].iter().enumerate() {
            let ru = rotation_between(have.0, want.0);
            // The forearm: the upper arm's turn, then from there to `fore`.
            let turned = apply(&ru, have.1);
            own[self.arm[s][0]] = Some(ru);
            own[self.arm[s][1]] = Some(matmul(&rotation_between(turned, want.1), &ru));
        }
        let mut rot = vec![IDENTITY; nb];
        let mut head = self.heads.clone();
        // Parents first: bones are sorted by name, so resolve by depth.
        let mut done = vec![false; nb];
        let mut left = nb;
        while left > 0 {
            let before = left;
            for i in 0..nb {
                if done[i] || self.parents[i].is_some_and(|p| !done[p]) {
                    continue;
                }
                let (prot, phead, prest) = match self.parents[i] {
                    Some(p) => (rot[p], head[p], self.heads[p]),
                    None => (IDENTITY, self.heads[i], self.heads[i]),
                };
                head[i] = add(phead, apply(&prot, sub(self.heads[i], prest)));
                rot[i] = own[i].unwrap_or(prot);
                done[i] = true;
                left -= 1;
            }
            if left == before {
                // A cycle of parents (a malformed skeleton): the rest keep
                // their rest pose.
                break;
            }
        }
        let (sh, ch) = heading_rad.sin_cos();
        let world = |p: V3| {
            [
                position_m[0] + p[0] * ch + p[1] * sh,
                position_m[1] - p[0] * sh + p[1] * ch,
                p[2],
            ]
        };
        let verts: Vec<V3> = self
            .rest
            .iter()
            .zip(&self.weights)
            .map(|(&v, w)| {
                let mut o = [0.0; 3];
                for &(b, bw) in w {
                    let b = b as usize;
                    o = add(o, mul(add(head[b], apply(&rot[b], sub(v, self.heads[b]))), bw));
                }
                world(o)
            })
            .collect();
        let h = |b: usize| world(head[b]);
        let mut j = [[0.0; 3]; JOINTS];
        j[joint::R_SHOULDER] = h(self.arm[0][0]);
        j[joint::R_ELBOW] = h(self.arm[0][1]);
        j[joint::R_WRIST] = h(self.wrist[0]);
        j[joint::L_SHOULDER] = h(self.arm[1][0]);
        j[joint::L_ELBOW] = h(self.arm[1][1]);
        j[joint::L_WRIST] = h(self.wrist[1]);
        j[joint::NECK] = mul(add(j[joint::R_SHOULDER], j[joint::L_SHOULDER]), 0.5);
        j[joint::R_HIP] = h(self.hip[0]);
        j[joint::L_HIP] = h(self.hip[1]);
        j[joint::MID_HIP] = mul(add(j[joint::R_HIP], j[joint::L_HIP]), 0.5);
        j[B25_R_KNEE] = h(self.knee[0]);
        j[B25_L_KNEE] = h(self.knee[1]);
        j[B25_R_ANKLE] = h(self.ankle[0]);
        j[B25_L_ANKLE] = h(self.ankle[1]);
        j[joint::R_EYE] = h(self.eye[0]);
        j[joint::L_EYE] = h(self.eye[1]);
        j[joint::NOSE] = verts[self.nose as usize];
        j[B25_R_EAR] = verts[self.ears[0] as usize];
        j[B25_L_EAR] = verts[self.ears[1] as usize];
        j[B25_R_BIG_TOE] = h(self.toe[0][0]);
        j[B25_L_BIG_TOE] = h(self.toe[0][1]);
        j[B25_R_SMALL_TOE] = h(self.toe[1][0]);
        j[B25_L_SMALL_TOE] = h(self.toe[1][1]);
        for (heel, ankle) in [(B25_R_HEEL, B25_R_ANKLE), (B25_L_HEEL, B25_L_ANKLE)] {
            j[heel] = [j[ankle][0], j[ankle][1], 0.01];
        }
        Posed { verts, joints: j }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn obj_faces_and_groups() {
        let d = std::env::temp_dir().join(format!("deixis-obj-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = write(
            &d,
            "a.obj",
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng other\nf 1 2 3\ng body\nf 1/1 2/2 3/3 4/4\n",
        );
        let (v, f) = parse_obj(&p, Some("body")).unwrap();
        assert_eq!((v.len(), f), (4, vec![vec![0, 1, 2, 3]]));
        let p = write(&d, "b.obj", "v 0 0 0\nf 1 2 3\n");
        assert!(parse_obj(&p, None).unwrap_err().0.contains("beyond the 1"));
        let p = write(&d, "c.obj", "v 0 nan 0\n");
        assert!(parse_obj(&p, None).unwrap_err().0.contains("line 1"));
        let _ = std::fs::remove_dir_all(&d);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// No text makes the OBJ, target or fitting parsers panic; each
        /// either parses or names its file.
        #[test]
        fn parsers_never_panic(text in "[ -~\n]{0,300}", lines in proptest::collection::vec("(v|f|g|verts|delete_verts|x_scale|obj_file|[0-9 .-]{1,30})[ 0-9./-]{0,40}", 0..20)) {
            let d = std::env::temp_dir().join(format!("deixis-prop-{}", std::process::id()));
            std::fs::create_dir_all(d.join("x")).unwrap();
            for t in [text.clone(), lines.join("\n")] {
                let p = write(&d, "t.obj", &t);
                if let Err(e) = parse_obj(&p, Some("body")) { prop_assert!(e.0.contains("t.obj")); }
                let p = write(&d, "t.target", &t);
                if let Err(e) = parse_target(&p, 50) { prop_assert!(e.0.contains("t.target")); }
                write(&d.join("x"), "x.mhclo", &t);
                write(&d.join("x"), "m.obj", "v 0 0 0\n");
                if let Err(e) = parse_proxy(&d.join("x"), 50) { prop_assert!(e.0.contains("x.mhclo") || e.0.contains(".obj")); }
            }
        }
    }
}
