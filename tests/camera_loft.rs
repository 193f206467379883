//! The loft trunk family, head postures and mesh animals: truth against analytic and
//! independently computed values.

use livestock_perception::camera::barn::{
    barn_with_styled_animal, AnimalDims, AnimalStyle, Placement, Species, Trunk,
};
use livestock_perception::camera::truth::measure;

#[test]
fn explore() {
    for species in Species::ALL {
        for trunk in Trunk::ALL {
            let style = AnimalStyle { trunk, ..AnimalStyle::default() };
            let dims = AnimalDims::of(species);
            let (scene, body) = barn_with_styled_animal(species, &dims, &style, &Placement::default());
            let t0 = std::time::Instant::now();
            let t = measure(&scene, &body).expect("measures");
            println!("{species} {trunk:?} {:?} {t:#?}", t0.elapsed());
        }
    }
}

#[test]
fn debug_tip() {
    use livestock_perception::camera::loft::{animal_trunk, trunk_stations};
    use livestock_perception::camera::{Ray, Vec3};
    let dims = AnimalDims::of(Species::Cattle);
    let st = trunk_stations(Species::Cattle, &dims);
    println!("{:?}\n{:?}\n{:?}", st[0], st[st.len() - 2], st[st.len() - 1]);
    let (mesh, lm) = animal_trunk(Species::Cattle, &dims).unwrap();
    println!("{mesh:?} {lm:?}");
    for dz in [0.0, 1e-6, 1e-3, 0.01, 0.1] {
        let ray = Ray::new(Vec3::new(5.0, 0.0, lm.shoulder_z + dz), -Vec3::x());
        println!("{dz}: {:?} {:?}", mesh.intersect(&ray, 0.0, 100.0), mesh.intersect_brute_force(&ray, 0.0, 100.0));
    }
}
