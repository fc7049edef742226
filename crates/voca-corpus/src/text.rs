//! The corpus text, written for this project: sentences generated from templates and word lists
//! of this file (no sentence is taken from an existing corpus).
//!
//! English: statements, questions, numbers, times and prices, short exclamations and long
//! two-clause lines, with word lists chosen so every English phone and most consonant–vowel pairs
//! occur (see the coverage test). Other languages: simple subject–verb–object sentences, questions
//! and numbers, with forms chosen so each sentence is grammatical (articles in the right case,
//! verbs in the third person singular).
//!
//! The committed files `data/<lang>_sentences.txt` are the output of [`english`] and [`other`]
//! for [`TEXT_SEED`]; `voca-corpus sentences` writes them again, and a test checks they agree.

use std::collections::BTreeSet;

use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seed of the committed sentence files.
pub const TEXT_SEED: u64 = 2019;
/// Number of English sentences in the committed file.
pub const ENGLISH_COUNT: usize = 2400;
/// Number of sentences per other language in the committed files.
pub const OTHER_COUNT: usize = 300;
/// Languages with sentence files besides English.
pub const OTHER_LANGUAGES: [&str; 8] = ["de", "fr", "es", "it", "pt", "nl", "pl", "ru"];

// ---------------------------------------------------------------------------------------------
// English word lists

const NAMES: &[&str] = &[
    "Anna", "Ben", "Chloe", "David", "Ethan", "Fiona", "George", "Hannah", "Isaac", "Julia", "Kevin", "Laura", "Marcus", "Nora", "Oliver",
    "Paula", "Quentin", "Rosa", "Samuel", "Thea", "Umar", "Vivian", "Walter", "Xavier", "Yusuf", "Zoe", "Bob", "Joy", "Hugh", "Ruth",
    "Bertha", "Judith", "Theo", "Martha", "Joshua", "Zachary", "Roger", "Sheila", "Gemma", "Vaughn",
];

/// (singular, plural)
const NOUNS: &[(&str, &str)] = &[
    ("apple", "apples"),
    ("boat", "boats"),
    ("book", "books"),
    ("bottle", "bottles"),
    ("bridge", "bridges"),
    ("butcher", "butchers"),
    ("cabbage", "cabbages"),
    ("camera", "cameras"),
    ("castle", "castles"),
    ("chair", "chairs"),
    ("cherry", "cherries"),
    ("child", "children"),
    ("coin", "coins"),
    ("cookie", "cookies"),
    ("cow", "cows"),
    ("dog", "dogs"),
    ("door", "doors"),
    ("dragon", "dragons"),
    ("engine", "engines"),
    ("feather", "feathers"),
    ("fish", "fish"),
    ("flower", "flowers"),
    ("garage", "garages"),
    ("garden", "gardens"),
    ("giraffe", "giraffes"),
    ("guitar", "guitars"),
    ("hammer", "hammers"),
    ("horse", "horses"),
    ("house", "houses"),
    ("island", "islands"),
    ("jacket", "jackets"),
    ("judge", "judges"),
    ("kettle", "kettles"),
    ("king", "kings"),
    ("kitten", "kittens"),
    ("ladder", "ladders"),
    ("lamp", "lamps"),
    ("letter", "letters"),
    ("lion", "lions"),
    ("map", "maps"),
    ("monkey", "monkeys"),
    ("mountain", "mountains"),
    ("mouse", "mice"),
    ("mushroom", "mushrooms"),
    ("needle", "needles"),
    ("noise", "noises"),
    ("orange", "oranges"),
    ("owl", "owls"),
    ("oyster", "oysters"),
    ("painting", "paintings"),
    ("pebble", "pebbles"),
    ("penguin", "penguins"),
    ("pillow", "pillows"),
    ("pizza", "pizzas"),
    ("puppy", "puppies"),
    ("puzzle", "puzzles"),
    ("queen", "queens"),
    ("rabbit", "rabbits"),
    ("ribbon", "ribbons"),
    ("river", "rivers"),
    ("rocket", "rockets"),
    ("sandwich", "sandwiches"),
    ("sheep", "sheep"),
    ("shoe", "shoes"),
    ("soup", "soups"),
    ("spoon", "spoons"),
    ("table", "tables"),
    ("teacher", "teachers"),
    ("thimble", "thimbles"),
    ("thread", "threads"),
    ("tiger", "tigers"),
    ("toy", "toys"),
    ("treasure", "treasures"),
    ("truck", "trucks"),
    ("umbrella", "umbrellas"),
    ("valley", "valleys"),
    ("violin", "violins"),
    ("wagon", "wagons"),
    ("whale", "whales"),
    ("window", "windows"),
    ("wolf", "wolves"),
    ("yacht", "yachts"),
    ("zebra", "zebras"),
    ("zoo", "zoos"),
    ("voice", "voices"),
    ("vision", "visions"),
    ("measure", "measures"),
    ("boy", "boys"),
    ("page", "pages"),
    ("thumb", "thumbs"),
    ("mother", "mothers"),
    ("brother", "brothers"),
    ("father", "fathers"),
    ("wreath", "wreaths"),
    ("path", "paths"),
    ("moth", "moths"),
    ("sugar", "sugar"),
    ("cushion", "cushions"),
    ("bush", "bushes"),
    ("cook", "cooks"),
    ("woman", "women"),
    ("bull", "bulls"),
    ("pudding", "puddings"),
    ("hood", "hoods"),
    ("soybean", "soybeans"),
    ("voyage", "voyages"),
    ("choice", "choices"),
    ("foyer", "foyers"),
    ("royal guard", "royal guards"),
    ("boiler", "boilers"),
    ("ointment", "ointments"),
    ("thigh", "thighs"),
    ("thousand", "thousands"),
    ("theme", "themes"),
    ("thought", "thoughts"),
    ("gown", "gowns"),
    ("guide", "guides"),
    ("goose", "geese"),
    ("gate", "gates"),
    ("yak", "yaks"),
    ("yawn", "yawns"),
    ("yard", "yards"),
    ("youth", "youths"),
    ("zone", "zones"),
    ("zero", "zeros"),
    ("xylophone", "xylophones"),
    ("genre", "genres"),
    ("rouge", "rouges"),
    ("decision", "decisions"),
    ("shirt", "shirts"),
    ("shape", "shapes"),
    ("shovel", "shovels"),
    ("chain", "chains"),
    ("chalk", "chalks"),
    ("chowder", "chowders"),
    ("vase", "vases"),
    ("vow", "vows"),
    ("vault", "vaults"),
    ("volume", "volumes"),
    ("wound", "wounds"),
    ("pie", "pies"),
    ("boot", "boots"),
    ("moose", "moose"),
    ("mood", "moods"),
    ("nook", "nooks"),
    ("rookie", "rookies"),
    ("hoist", "hoists"),
    ("jaw", "jaws"),
    ("jade", "jades"),
    ("juice", "juices"),
    ("fate", "fates"),
    ("food", "foods"),
    ("spa", "spas"),
    ("sofa", "sofas"),
    ("banjo", "banjos"),
    ("igloo", "igloos"),
    ("cowboy", "cowboys"),
    ("tattoo", "tattoos"),
    ("menu", "menus"),
    ("halo", "halos"),
    ("bureau", "bureaus"),
    ("kangaroo", "kangaroos"),
    ("avocado", "avocados"),
    ("tomato", "tomatoes"),
    ("potato", "potatoes"),
    ("yoyo", "yoyos"),
    ("gazebo", "gazebos"),
    ("bayou", "bayous"),
    ("usher", "ushers"),
    ("goodbye", "goodbyes"),
    ("hula hoop", "hula hoops"),
    ("thumbtack", "thumbtacks"),
    ("thistle", "thistles"),
];

const ADJECTIVES: &[&str] = &[
    "big",
    "small",
    "happy",
    "tired",
    "lazy",
    "brave",
    "quiet",
    "noisy",
    "shiny",
    "purple",
    "yellow",
    "orange",
    "golden",
    "smooth",
    "rough",
    "cheap",
    "huge",
    "tiny",
    "beige",
    "usual",
    "casual",
    "thick",
    "thin",
    "smooth",
    "bumpy",
    "chewy",
    "juicy",
    "fresh",
    "frozen",
    "warm",
    "cool",
    "soft",
    "loud",
    "young",
    "old",
    "strange",
    "clever",
    "gentle",
    "pleasant",
    "broken",
    "muddy",
    "wooden",
    "wet",
    "dry",
    "heavy",
    "hungry",
    "ancient",
    "modern",
    "joyful",
    "foolish",
    "boyish",
    "awkward",
    "elegant",
    "good",
    "full",
    "cooked",
    "hooked",
    "woolen",
    "loyal",
    "royal",
    "oily",
    "thoughtful",
    "thirsty",
    "gauzy",
    "gooey",
    "yawning",
    "yellowish",
    "zesty",
    "zany",
    "shady",
    "shaky",
    "chalky",
    "chubby",
    "vast",
    "vague",
    "jaunty",
    "moody",
    "new",
    "hot",
    "hazy",
    "hollow",
    "showy",
    "snowy",
    "navy",
    "shallow",
    "mellow",
];

/// (base, past)
const VERBS: &[(&str, &str)] = &[
    ("bring", "brought"),
    ("buy", "bought"),
    ("carry", "carried"),
    ("catch", "caught"),
    ("choose", "chose"),
    ("clean", "cleaned"),
    ("draw", "drew"),
    ("drop", "dropped"),
    ("enjoy", "enjoyed"),
    ("fetch", "fetched"),
    ("find", "found"),
    ("fix", "fixed"),
    ("follow", "followed"),
    ("grab", "grabbed"),
    ("hide", "hid"),
    ("hug", "hugged"),
    ("join", "joined"),
    ("keep", "kept"),
    ("kick", "kicked"),
    ("lift", "lifted"),
    ("measure", "measured"),
    ("move", "moved"),
    ("open", "opened"),
    ("paint", "painted"),
    ("pick", "picked"),
    ("push", "pushed"),
    ("see", "saw"),
    ("sell", "sold"),
    ("share", "shared"),
    ("show", "showed"),
    ("take", "took"),
    ("thank", "thanked"),
    ("throw", "threw"),
    ("touch", "touched"),
    ("wash", "washed"),
    ("watch", "watched"),
    ("weigh", "weighed"),
    ("wrap", "wrapped"),
    ("visit", "visited"),
    ("soothe", "soothed"),
    ("judge", "judged"),
    ("bathe", "bathed"),
    ("pull", "pulled"),
    ("cook", "cooked"),
    ("boil", "boiled"),
    ("avoid", "avoided"),
    ("destroy", "destroyed"),
    ("chew", "chewed"),
    ("shape", "shaped"),
    ("shove", "shoved"),
    ("view", "viewed"),
    ("guide", "guided"),
    ("hoist", "hoisted"),
    ("thaw", "thawed"),
    ("envy", "envied"),
    ("ignore", "ignored"),
    ("adore", "adored"),
    ("employ", "employed"),
];

const PLACES: &[&str] = &[
    "in the garden",
    "by the river",
    "under the bridge",
    "at the zoo",
    "on the beach",
    "near the church",
    "behind the garage",
    "inside the castle",
    "on the mountain",
    "in the kitchen",
    "at the market",
    "through the window",
    "beside the fountain",
    "in the valley",
    "on the boat",
    "at the station",
    "in the library",
    "on the roof",
    "under the table",
    "along the path",
];

const TIMES: &[&str] = &[
    "yesterday",
    "this morning",
    "last night",
    "on Tuesday",
    "on Thursday",
    "in June",
    "at noon",
    "every evening",
    "after lunch",
    "before breakfast",
    "last summer",
    "two weeks ago",
    "on her birthday",
    "during the storm",
    "at midnight",
];

const CONNECTIVES: &[&str] = &["because", "although", "and then", "while", "but", "so", "until", "even though", "whereas", "before"];

const SHORT_LINES: &[&str] = &[
    "Yes.",
    "No.",
    "Okay.",
    "Hello!",
    "Goodbye.",
    "Thank you.",
    "Oh, really?",
    "Not now.",
    "Why not?",
    "Wow!",
    "Be careful!",
    "Look out!",
    "Of course.",
    "Maybe later.",
    "Please wait.",
    "I see.",
    "Good morning.",
    "Good night.",
    "How are you?",
    "Me too.",
    "Hurry up!",
    "Stop!",
    "Come here.",
    "Well done!",
    "Never mind.",
    "Excuse me.",
    "What a surprise!",
    "Bravo!",
    "Oh no!",
    "Sure thing.",
    "Hmm, let me think.",
    "Pardon?",
    "Cheers!",
    "All right.",
    "Sounds good.",
    "Just a moment.",
    "Enjoy!",
    "Bye for now.",
    "Absolutely.",
    "I am sorry.",
];

/// Phrases that gather rare sounds (zh, oy, th, dh, ng, uh) and lip-heavy clusters.
const SOUND_PHRASES: &[&str] = &[
    "a beige garage",
    "the usual measure",
    "a casual vision",
    "pleasure and leisure",
    "a noisy boy with a toy",
    "the oily coin",
    "a thick thimble",
    "these three thin threads",
    "the smooth feather",
    "a young king singing",
    "the good wool hood",
    "a bumpy pebble path",
    "bubbles, babies and puppies",
    "five vivid violets",
    "a huge humming bee",
    "the bright white moonlight",
    "mama made moist muffins",
    "papa peeled plump peaches",
    "we wove warm wool",
    "cheap cheese and chips",
    "the judge's jolly jokes",
    "shy sheep shivering",
    "a rough cough",
    "the loud crowd outside",
    "a point of view",
    "fair hair over there",
    "pure cure",
    "a fire in the hour",
    "the world's first bird",
    "a clear year",
    "four more doors",
    "the far car park",
    "a spa house with a sofa hidden in the hall",
    "the usher's pudding and the cook's sugar",
    "a loyal cowboy on a long voyage",
    "the rookie's shovel in the nook",
    "their thoughtful theme about thousands of thistles",
    "a gooey goose in a gauzy gown",
    "youth yawning in the yard",
    "a zany zebra in the zone",
    "the genre of his decision",
    "a shady shirt in a shaky shape",
    "chalky chowder with a chain",
    "a vast vault of vague vows",
    "jaunty jade and juicy jaws",
    "moody moose in a new mood",
    "a halo over the bureau",
    "a kangaroo, an avocado and a tomato",
    "the igloo, the banjo and the yoyo",
    "a hazy hollow behind the gazebo",
    "the woman who stood by the woolen bush",
    "a tattoo of a menu by the bayou",
    "though they were there, thy voice was thin",
];

fn article(word: &str) -> &'static str {
    let c = word.chars().next().unwrap_or('x').to_ascii_lowercase();
    if matches!(c, 'a' | 'e' | 'i' | 'o') || (c == 'u' && !word.starts_with("us") && !word.starts_with("un")) { "an" } else { "a" }
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

fn np(rng: &mut ChaCha8Rng) -> String {
    let (noun, plural) = *NOUNS.choose(rng).unwrap();
    match rng.random_range(0..5) {
        0 => format!("the {noun}"),
        1 => {
            let adj = ADJECTIVES.choose(rng).unwrap();
            format!("{} {adj} {noun}", article(adj))
        }
        2 => format!("the {} {noun}", ADJECTIVES.choose(rng).unwrap()),
        3 => format!("{} {plural}", ["some", "two", "three", "many", "those", "these", "several"].choose(rng).unwrap()),
        _ => format!("{} {noun}", article(noun)),
    }
}

fn subject(rng: &mut ChaCha8Rng) -> String {
    match rng.random_range(0..3) {
        0 => NAMES.choose(rng).unwrap().to_string(),
        1 => {
            let (noun, _) = NOUNS.choose(rng).unwrap();
            format!("the {} {noun}", ADJECTIVES.choose(rng).unwrap())
        }
        _ => ["she", "he", "we", "they", "my aunt", "our neighbour", "the old man", "your father"].choose(rng).unwrap().to_string(),
    }
}

fn clause(rng: &mut ChaCha8Rng) -> String {
    let (_, past) = VERBS.choose(rng).unwrap();
    let mut s = format!("{} {past} {}", subject(rng), np(rng));
    if rng.random_bool(0.5) {
        s += " ";
        s += PLACES.choose(rng).unwrap();
    }
    if rng.random_bool(0.35) {
        s += " ";
        s += TIMES.choose(rng).unwrap();
    }
    s
}

fn number_words(rng: &mut ChaCha8Rng) -> String {
    let name = NAMES.choose(rng).unwrap();
    let (noun, plural) = *NOUNS.choose(rng).unwrap();
    match rng.random_range(0..9) {
        0 => format!("{name} paid {} dollars for {} {noun}.", rng.random_range(2..999), article(noun)),
        1 => format!("The train to {} leaves at {}:{:02}.", NAMES.choose(rng).unwrap(), rng.random_range(1..13), rng.random_range(0..60)),
        2 => format!(
            "Room {} is on the {} floor.",
            rng.random_range(100..999),
            ["first", "second", "third", "fourth", "fifth", "ninth", "twelfth"].choose(rng).unwrap()
        ),
        3 => format!("In {}, {name} counted {} {plural}.", rng.random_range(1850..2030), rng.random_range(3..5000)),
        4 => format!("About {} percent of the {plural} were {}.", rng.random_range(5..99), ADJECTIVES.choose(rng).unwrap()),
        5 => format!("Call me at {} {} {}.", rng.random_range(200..999), rng.random_range(100..999), rng.random_range(1000..9999)),
        6 => format!("The {noun} weighs {}.{} kilograms.", rng.random_range(1..90), rng.random_range(1..10)),
        7 => format!("Is it true that {name} owns {} {plural}?", rng.random_range(2..40)),
        _ => format!("Add {} and {}, then take away {}.", rng.random_range(2..100), rng.random_range(2..100), rng.random_range(1..50)),
    }
}

fn question(rng: &mut ChaCha8Rng) -> String {
    let name = NAMES.choose(rng).unwrap();
    let (base, _) = *VERBS.choose(rng).unwrap();
    let (noun, plural) = *NOUNS.choose(rng).unwrap();
    match rng.random_range(0..8) {
        0 => format!("Did {name} {base} {}?", np(rng)),
        1 => format!("Where is the {} {noun}?", ADJECTIVES.choose(rng).unwrap()),
        2 => format!("Why would {} {base} {}?", subject(rng), np(rng)),
        3 => format!("How many {plural} can you {base} {}?", TIMES.choose(rng).unwrap()),
        4 => format!("Could you {base} {} {}, please?", np(rng), PLACES.choose(rng).unwrap()),
        5 => format!("Who wants to {base} the {noun}?"),
        6 => format!("Is the {noun} {} or {}?", ADJECTIVES.choose(rng).unwrap(), ADJECTIVES.choose(rng).unwrap()),
        _ => format!("What did {name} see {}?", PLACES.choose(rng).unwrap()),
    }
}

/// English sentences, `n` distinct ones for `seed`.
pub fn english(n: usize, seed: u64) -> Vec<String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seen = BTreeSet::new();
    let mut out = Vec::with_capacity(n);
    let mut short = SHORT_LINES.iter();
    let mut tries = 0;
    while out.len() < n && tries < n * 50 {
        tries += 1;
        let kind = rng.random_range(0..100);
        let s = match kind {
            0..=3 => match short.next() {
                Some(s) => s.to_string(),
                None => format!("{}!", capitalise(NAMES.choose(&mut rng).unwrap())),
            },
            4..=33 => format!("{}.", capitalise(&clause(&mut rng))),
            34..=53 => question(&mut rng),
            54..=65 => number_words(&mut rng),
            66..=75 => format!("{} {} {}.", capitalise(&clause(&mut rng)), CONNECTIVES.choose(&mut rng).unwrap(), clause(&mut rng)),
            76..=79 => {
                let (a, _) = *NOUNS.choose(&mut rng).unwrap();
                let (b, _) = *NOUNS.choose(&mut rng).unwrap();
                let adj = ADJECTIVES.choose(&mut rng).unwrap();
                match rng.random_range(0..3) {
                    0 => format!("The {a} and the {b} were {adj}."),
                    1 => format!("Was the {a} near {} {adj} {b}?", article(adj)),
                    _ => format!("{} put the {a} next to the {b}.", NAMES.choose(&mut rng).unwrap()),
                }
            }
            80..=89 => {
                let p = SOUND_PHRASES.choose(&mut rng).unwrap();
                match rng.random_range(0..4) {
                    0 => format!("{} talked about {p}.", NAMES.choose(&mut rng).unwrap()),
                    1 => format!("Have you ever seen {p}?"),
                    2 => format!("There was {p} {}.", PLACES.choose(&mut rng).unwrap()),
                    _ => format!("{}, said {}.", capitalise(p), NAMES.choose(&mut rng).unwrap()),
                }
            }
            _ => format!(
                "{}, {} {}, {}.",
                capitalise(&clause(&mut rng)),
                CONNECTIVES.choose(&mut rng).unwrap(),
                clause(&mut rng),
                ["and nobody noticed", "which surprised everyone", "as usual", "for the third time", "without a word"]
                    .choose(&mut rng)
                    .unwrap()
            ),
        };
        if seen.insert(s.clone()) {
            out.push(s);
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Other languages: subject (nominative, with article), verb (3rd person singular, takes a direct
// object), object (accusative or direct-object form, inanimate), place/time adverbial, a question
// pattern and number sentences.

struct Lang {
    subjects: &'static [&'static str],
    verbs: &'static [&'static str],
    objects: &'static [&'static str],
    adverbials: &'static [&'static str],
    /// How a yes/no question is made from subject, verb, object.
    question: fn(&str, &str, &str) -> String,
    /// Number sentences; `{}` is replaced by a number, `{h}` by an hour.
    numbers: &'static [&'static str],
    /// Fixed short lines.
    short: &'static [&'static str],
}

fn q_invert(s: &str, v: &str, o: &str) -> String {
    format!("{} {} {o}?", capitalise(v), lower_first(s))
}
fn q_intonation(s: &str, v: &str, o: &str) -> String {
    format!("{s} {v} {o}?")
}
fn q_fr(s: &str, v: &str, o: &str) -> String {
    format!("Est-ce que {} {v} {o} ?", lower_first(s))
}
fn q_es(s: &str, v: &str, o: &str) -> String {
    format!("¿{s} {v} {o}?")
}
fn q_pl(s: &str, v: &str, o: &str) -> String {
    format!("Czy {} {v} {o}?", lower_first(s))
}

/// The subject of a question or second clause: its first letter lowered (every subject starts with
/// an article, a possessive or a common noun; German nouns keep their capital after the article).
fn lower_first(s: &str) -> String {
    let mut c = s.chars();
    c.next().map(|f| f.to_lowercase().collect::<String>() + c.as_str()).unwrap_or_default()
}

fn lang(code: &str) -> Lang {
    match code {
        "de" => Lang {
            subjects: &[
                "Der Hund",
                "Die Katze",
                "Das Kind",
                "Mein Bruder",
                "Meine Schwester",
                "Der Lehrer",
                "Die Ärztin",
                "Unser Nachbar",
                "Die Großmutter",
                "Der Bäcker",
                "Das Mädchen",
                "Der Junge",
            ],
            verbs: &["sieht", "sucht", "findet", "kauft", "malt", "trägt", "holt", "braucht"],
            objects: &[
                "den Ball",
                "die Blume",
                "das Buch",
                "den Schlüssel",
                "die Tasche",
                "das Fahrrad",
                "den Apfel",
                "die Zeitung",
                "das Brot",
                "den Stuhl",
                "die Lampe",
                "das Geschenk",
            ],
            adverbials: &["heute", "im Garten", "am Morgen", "jeden Tag", "in der Küche", "am Abend", "schon wieder", "auf dem Markt"],
            question: q_invert,
            numbers: &["Es ist {h} Uhr.", "Das kostet {} Euro.", "Wir wohnen in Zimmer {}.", "Der Zug hat {} Minuten Verspätung."],
            short: &["Ja.", "Nein.", "Danke schön!", "Guten Morgen.", "Wie geht es dir?", "Bis bald!", "Entschuldigung.", "Natürlich."],
        },
        "fr" => Lang {
            subjects: &[
                "Le chien",
                "La chatte",
                "Mon frère",
                "Ma sœur",
                "Le professeur",
                "La voisine",
                "Notre oncle",
                "Le boulanger",
                "La petite fille",
                "Le garçon",
                "Ma grand-mère",
                "Le médecin",
            ],
            verbs: &["regarde", "cherche", "trouve", "achète", "dessine", "porte", "prend", "aime"],
            objects: &[
                "le ballon",
                "la fleur",
                "le livre",
                "la clé",
                "le sac",
                "la bicyclette",
                "une pomme",
                "le journal",
                "du pain",
                "la chaise",
                "la lampe",
                "un cadeau",
            ],
            adverbials: &[
                "aujourd'hui",
                "dans le jardin",
                "ce matin",
                "tous les jours",
                "dans la cuisine",
                "ce soir",
                "encore",
                "au marché",
            ],
            question: q_fr,
            numbers: &["Il est {h} heures.", "Cela coûte {} euros.", "Nous habitons au numéro {}.", "Le train a {} minutes de retard."],
            short: &["Oui.", "Non.", "Merci beaucoup !", "Bonjour.", "Comment ça va ?", "À bientôt !", "Pardon.", "Bien sûr."],
        },
        "es" => Lang {
            subjects: &[
                "El perro",
                "La gata",
                "Mi hermano",
                "Mi hermana",
                "El profesor",
                "La vecina",
                "Nuestro tío",
                "El panadero",
                "La niña",
                "El chico",
                "Mi abuela",
                "La doctora",
            ],
            verbs: &["mira", "busca", "encuentra", "compra", "dibuja", "lleva", "toma", "quiere"],
            objects: &[
                "la pelota",
                "la flor",
                "el libro",
                "la llave",
                "el bolso",
                "la bicicleta",
                "una manzana",
                "el periódico",
                "el pan",
                "la silla",
                "la lámpara",
                "un regalo",
            ],
            adverbials: &[
                "hoy",
                "en el jardín",
                "por la mañana",
                "todos los días",
                "en la cocina",
                "por la noche",
                "otra vez",
                "en el mercado",
            ],
            question: q_es,
            numbers: &[
                "Son las {h} de la tarde.",
                "Cuesta {} euros.",
                "Vivimos en el número {}.",
                "El tren llega con {} minutos de retraso.",
            ],
            short: &["Sí.", "No.", "¡Muchas gracias!", "Buenos días.", "¿Qué tal?", "¡Hasta luego!", "Perdón.", "Claro."],
        },
        "it" => Lang {
            subjects: &[
                "Il cane",
                "La gatta",
                "Mio fratello",
                "Mia sorella",
                "Il maestro",
                "La vicina",
                "Lo zio",
                "Il fornaio",
                "La bambina",
                "Il ragazzo",
                "La nonna",
                "Il medico",
            ],
            verbs: &["guarda", "cerca", "trova", "compra", "disegna", "porta", "prende", "vuole"],
            objects: &[
                "la palla",
                "il fiore",
                "il libro",
                "la chiave",
                "la borsa",
                "la bicicletta",
                "una mela",
                "il giornale",
                "il pane",
                "la sedia",
                "la lampada",
                "un regalo",
            ],
            adverbials: &["oggi", "nel giardino", "stamattina", "ogni giorno", "in cucina", "stasera", "di nuovo", "al mercato"],
            question: q_intonation,
            numbers: &["Sono le {h}.", "Costa {} euro.", "Abitiamo al numero {}.", "Il treno ha {} minuti di ritardo."],
            short: &["Sì.", "No.", "Grazie mille!", "Buongiorno.", "Come stai?", "A presto!", "Scusi.", "Certo."],
        },
        "pt" => Lang {
            subjects: &[
                "O cão",
                "A gata",
                "O meu irmão",
                "A minha irmã",
                "O professor",
                "A vizinha",
                "O nosso tio",
                "O padeiro",
                "A menina",
                "O rapaz",
                "A avó",
                "A médica",
            ],
            verbs: &["vê", "procura", "encontra", "compra", "desenha", "leva", "pega", "quer"],
            objects: &[
                "a bola",
                "a flor",
                "o livro",
                "a chave",
                "a mala",
                "a bicicleta",
                "uma maçã",
                "o jornal",
                "o pão",
                "a cadeira",
                "o candeeiro",
                "um presente",
            ],
            adverbials: &["hoje", "no jardim", "de manhã", "todos os dias", "na cozinha", "à noite", "outra vez", "no mercado"],
            question: q_intonation,
            numbers: &["São {h} horas.", "Custa {} euros.", "Moramos no número {}.", "O comboio tem {} minutos de atraso."],
            short: &["Sim.", "Não.", "Muito obrigado!", "Bom dia.", "Como estás?", "Até logo!", "Desculpe.", "Claro."],
        },
        "nl" => Lang {
            subjects: &[
                "De hond",
                "De kat",
                "Mijn broer",
                "Mijn zus",
                "De leraar",
                "De buurvrouw",
                "Onze oom",
                "De bakker",
                "Het meisje",
                "De jongen",
                "Oma",
                "De dokter",
            ],
            verbs: &["ziet", "zoekt", "vindt", "koopt", "tekent", "draagt", "pakt", "haalt"],
            objects: &[
                "de bal",
                "de bloem",
                "het boek",
                "de sleutel",
                "de tas",
                "de fiets",
                "een appel",
                "de krant",
                "het brood",
                "de stoel",
                "de lamp",
                "een cadeau",
            ],
            adverbials: &["vandaag", "in de tuin", "vanochtend", "elke dag", "in de keuken", "vanavond", "alweer", "op de markt"],
            question: q_invert,
            numbers: &["Het is {h} uur.", "Dat kost {} euro.", "Wij wonen op nummer {}.", "De trein heeft {} minuten vertraging."],
            short: &["Ja.", "Nee.", "Dank je wel!", "Goedemorgen.", "Hoe gaat het?", "Tot ziens!", "Sorry.", "Natuurlijk."],
        },
        "pl" => Lang {
            subjects: &[
                "Pies",
                "Kot",
                "Mój brat",
                "Moja siostra",
                "Nauczyciel",
                "Sąsiadka",
                "Nasz wujek",
                "Piekarz",
                "Dziewczynka",
                "Chłopiec",
                "Babcia",
                "Lekarka",
            ],
            verbs: &["widzi", "ma", "kupuje", "lubi", "bierze", "rysuje", "niesie", "znajduje"],
            objects: &["piłkę", "kwiat", "książkę", "klucz", "torbę", "rower", "jabłko", "gazetę", "chleb", "krzesło", "lampę", "prezent"],
            adverbials: &["dzisiaj", "w ogrodzie", "rano", "codziennie", "w kuchni", "wieczorem", "znowu", "na targu"],
            question: q_pl,
            // likewise in Polish
            numbers: &[
                "Autobus numer {} jedzie do centrum.",
                "Mieszkamy pod numerem {}.",
                "Otwórz stronę {}.",
                "Pociąg odjeżdża z peronu {h}.",
            ],
            short: &["Tak.", "Nie.", "Dziękuję bardzo!", "Dzień dobry.", "Jak się masz?", "Do zobaczenia!", "Przepraszam.", "Oczywiście."],
        },
        "ru" => Lang {
            subjects: &[
                "Собака",
                "Кошка",
                "Мой брат",
                "Моя сестра",
                "Учитель",
                "Соседка",
                "Наш дядя",
                "Пекарь",
                "Девочка",
                "Мальчик",
                "Бабушка",
                "Врач",
            ],
            verbs: &["видит", "ищет", "находит", "покупает", "рисует", "несёт", "берёт", "любит"],
            objects: &["мяч", "цветок", "книгу", "ключ", "сумку", "велосипед", "яблоко", "газету", "хлеб", "стул", "лампу", "подарок"],
            adverbials: &["сегодня", "в саду", "утром", "каждый день", "на кухне", "вечером", "опять", "на рынке"],
            question: q_intonation,
            // number words agree with their noun in Russian; these patterns keep the number invariant
            numbers: &[
                "Автобус номер {} идёт в центр.",
                "Мы живём в доме номер {}.",
                "Откройте страницу {}.",
                "Поезд отходит с платформы {h}.",
            ],
            short: &["Да.", "Нет.", "Большое спасибо!", "Доброе утро.", "Как дела?", "До свидания!", "Извините.", "Конечно."],
        },
        other => panic!("no sentence templates for language `{other}`"),
    }
}

/// Sentences in one of [`OTHER_LANGUAGES`], `n` distinct ones for `seed`.
///
/// # Panics
///
/// For a language without templates.
pub fn other(code: &str, n: usize, seed: u64) -> Vec<String> {
    let l = lang(code);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ code.bytes().fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b))));
    let mut seen = BTreeSet::new();
    let mut out = Vec::with_capacity(n);
    let mut short = l.short.iter();
    let mut tries = 0;
    while out.len() < n && tries < n * 50 {
        tries += 1;
        let (s, v, o) = (*l.subjects.choose(&mut rng).unwrap(), *l.verbs.choose(&mut rng).unwrap(), *l.objects.choose(&mut rng).unwrap());
        let a = *l.adverbials.choose(&mut rng).unwrap();
        let line = match rng.random_range(0..20) {
            0 => match short.next() {
                Some(s) => s.to_string(),
                None => continue,
            },
            1..=9 => format!("{s} {v} {o} {a}."),
            10..=11 => format!("{s} {v} {o}."),
            12..=15 => (l.question)(s, v, o),
            16..=17 => {
                let hour = rng.random_range(2..12).to_string();
                l.numbers.choose(&mut rng).unwrap().replace("{h}", &hour).replace("{}", &rng.random_range(2..100).to_string())
            }
            _ => {
                let (s2, v2, o2) =
                    (*l.subjects.choose(&mut rng).unwrap(), *l.verbs.choose(&mut rng).unwrap(), *l.objects.choose(&mut rng).unwrap());
                format!("{s} {v} {o} {a}, {} {v2} {o2}.", lower_first(s2))
            }
        };
        if seen.insert(line.clone()) {
            out.push(line);
        }
    }
    out
}

/// The sentences of a language as the committed file holds them, one per line.
pub fn file_text(code: &str) -> String {
    let lines = if code == "en" { english(ENGLISH_COUNT, TEXT_SEED) } else { other(code, OTHER_COUNT, TEXT_SEED) };
    lines.join("\n") + "\n"
}

/// Path of a language's committed sentence file.
pub fn sentence_file(code: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(format!("{code}_sentences.txt"))
}

/// Loads a language's sentences from its committed file.
pub fn load(code: &str) -> anyhow::Result<Vec<String>> {
    let path = sentence_file(code);
    let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(text.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect())
}

/// How well phone sequences cover the phone set: counts of phones and of phone pairs.
#[derive(Clone, Debug, Default)]
pub struct Coverage {
    /// Occurrences of each phone, in [`crate::Phone::ALL`] order.
    pub phones: Vec<usize>,
    /// Occurrences of each adjacent pair (within a line, across words).
    pub diphones: std::collections::BTreeMap<(crate::Phone, crate::Phone), usize>,
}

impl Coverage {
    /// Counts phones and pairs of phone sequences.
    pub fn of(lines: &[Vec<crate::Phone>]) -> Self {
        let mut c = Coverage { phones: vec![0; crate::Phone::ALL.len()], ..Default::default() };
        for l in lines {
            for p in l {
                c.phones[p.index()] += 1;
            }
            for w in l.windows(2) {
                *c.diphones.entry((w[0], w[1])).or_default() += 1;
            }
        }
        c
    }

    /// The speech phones (all but silence) seen fewer than `n` times.
    pub fn rare(&self, n: usize) -> Vec<crate::Phone> {
        crate::Phone::ALL[1..].iter().copied().filter(|p| self.phones[p.index()] < n).collect()
    }

    /// Of all consonant–vowel and vowel–consonant pairs (24 × 15 × 2), the fraction seen.
    pub fn cv_fraction(&self) -> f64 {
        let (mut seen, mut total) = (0, 0);
        for &a in &crate::Phone::ALL[1..] {
            for &b in &crate::Phone::ALL[1..] {
                if a.is_vowel() != b.is_vowel() {
                    total += 1;
                    if self.diphones.contains_key(&(a, b)) {
                        seen += 1;
                    }
                }
            }
        }
        f64::from(seen) / f64::from(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn english_has_enough_distinct_varied_lines() {
        let s = english(ENGLISH_COUNT, TEXT_SEED);
        assert_eq!(s.len(), ENGLISH_COUNT);
        let q = s.iter().filter(|l| l.ends_with('?')).count();
        let digits = s.iter().filter(|l| l.chars().any(|c| c.is_ascii_digit())).count();
        let words = |l: &String| l.split_whitespace().count();
        let short = s.iter().filter(|l| words(l) <= 3).count();
        let long = s.iter().filter(|l| words(l) >= 15).count();
        assert!(q > 300 && digits > 200 && short >= 30 && long > 200, "questions {q}, numbers {digits}, short {short}, long {long}");
        assert_eq!(english(50, 7), english(50, 7), "deterministic");
    }

    #[test]
    fn other_languages_have_a_few_hundred_lines() {
        for code in OTHER_LANGUAGES {
            let s = other(code, OTHER_COUNT, TEXT_SEED);
            assert_eq!(s.len(), OTHER_COUNT, "{code}");
            assert!(s.iter().filter(|l| l.ends_with('?')).count() > 20, "{code}: questions");
        }
    }

    #[test]
    fn committed_files_are_the_generators_output() {
        for code in std::iter::once("en").chain(OTHER_LANGUAGES) {
            let committed = std::fs::read_to_string(sentence_file(code)).unwrap();
            assert!(committed == file_text(code), "{code}: data/{code}_sentences.txt differs; run `voca-corpus sentences`");
        }
    }

    #[test]
    fn articles_agree() {
        assert_eq!(article("apple"), "an");
        assert_eq!(article("usual"), "a");
        assert_eq!(article("umbrella"), "an");
        assert_eq!(article("dog"), "a");
    }
}
