//! Helpers shared by the integration tests.

use voca_corpus::{Engine, Engines};

/// The engines, or `None` with a printed reason when the one asked for is not installed.
pub fn engines_with(engine: Engine) -> Option<&'static Engines> {
    let e = Engines::detect();
    if e.has(engine) {
        Some(e)
    } else {
        let why: Vec<_> = e.missing.iter().filter(|m| m.starts_with(engine.name())).cloned().collect();
        voca::testing::missing(format!("{} is not installed here ({})", engine.name(), why.join("; ")));
        None
    }
}

/// Sentences that bring out every English phone, for the phone-table and timing tests.
pub const ENGLISH: [&str; 4] = [
    "The quick brown fox jumps over the lazy dog. She sells sea shells; measure the pleasure of a vision.",
    "Thick judges chew cheap cherries, and the young king sang. Would you join Hugh at the zoo on Tuesday?",
    "Boys enjoy noisy toys. Our cow found a mouse in the house. Ninety-nine balloons, 1,234 apples, 17.5 percent!",
    "Is it ten past two? The bottle's button, a little kitten. Car, four, here, there, tour, fire, hour, world, bird.",
];

/// One paragraph per other language, with the sounds that language has and English lacks.
pub const OTHER: [(&str, &str); 8] = [
    (
        "de",
        "Zwölf Boxkämpfer jagen Viktor quer über den großen Sylter Deich. Ich möchte heute Abend ein Buch lesen. Pfeffer, Zucker, Ächzen, Ökonomie, Bäume, Frau, neu, Licht, Nacht, Pferd.",
    ),
    (
        "fr",
        "Portez ce vieux whisky au juge blond qui fume. Où est la gare, s'il vous plaît? Oui, huit, lui, feuille, œuf, peur, deux, vin, bon, blanc, un, agneau, rue, roue, champ.",
    ),
    (
        "es",
        "El veloz murciélago hindú comía feliz cardillo y kiwi. ¿Dónde está la estación de tren? Perro, pero, llave, yo, chico, jamón, gente, guerra, ciudad, zapato, haba.",
    ),
    (
        "it",
        "Quel vituperabile xenofobo zelante assaggia il whisky ed esclama alleluja. Gnocchi, figlio, sciarpa, pizza, zero, ghiaccio, chiesa, gelato, cena, uomo.",
    ),
    (
        "pt",
        "Um pequeno jabuti xereta viu dez cegonhas felizes. Onde fica a estação? Coração, pão, mãe, filho, ninho, chave, janela, rua, carro, bem, sim.",
    ),
    (
        "nl",
        "Pa's wijze lynx bezag vroom het fikse aquaduct. Waar is het station? Huis, ui, goed, reus, deur, eeuw, nieuw, ijs, schip, graag, zacht.",
    ),
    (
        "pl",
        "Pchnąć w tę łódź jeża lub ośm skrzyń fig. Gdzie jest dworzec? Szczęście, źrebię, dziękuję, rzeka, żaba, ćma, świat, cześć, ręka, mąż.",
    ),
    (
        "ru",
        "Съешь же ещё этих мягких французских булок, да выпей чаю. Где находится вокзал? Щука, жук, цапля, чай, шум, хлеб, любовь, семья, мир, объём, ёлка.",
    ),
];
